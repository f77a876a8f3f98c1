"""Refuse a commit message whose subject runs over 72 characters.

The project's habit (BRIEF.md): a subject of at most 72 characters, the details in the body,
after one blank line. Git reads everything up to the first blank line as the subject, so a
second line that is not blank makes the subject longer too. Run by pre-commit at the
``commit-msg`` stage with the message file's path; lines git strips (``#`` comments) are not
part of the message.
"""

from __future__ import annotations

import sys
from pathlib import Path

MAX_SUBJECT = 72


def problems(message: str) -> list[str]:
    """List what is wrong with a commit message's subject.

    Parameters
    ----------
    message : str
        The message as git wrote it to the message file (comment lines included).

    Returns
    -------
    list of str
        One line per problem; empty when the subject is fine (an empty message is git's
        to refuse).
    """
    lines = [line.rstrip() for line in message.splitlines() if not line.startswith('#')]
    while lines and not lines[0]:
        lines.pop(0)
    if not lines:
        return []
    out = []
    if len(lines[0]) > MAX_SUBJECT:
        out.append(
            f'subject is {len(lines[0])} characters, over {MAX_SUBJECT}: '
            'put the details in the body, after a blank line'
        )
    if len(lines) > 1 and lines[1]:
        out.append('line 2 is not blank: git would read it as part of the subject')
    return out


def main(argv: list[str]) -> int:
    """Check the message file named by ``argv[0]``; print the problems, 1 if any."""
    if len(argv) != 1:
        print('usage: commit_subject.py MESSAGE_FILE', file=sys.stderr)
        return 2
    try:
        message = Path(argv[0]).read_text(encoding='utf-8', errors='replace')
    except OSError as exc:
        print(f'commit_subject.py: cannot read {argv[0]}: {exc.strerror}', file=sys.stderr)
        return 2
    found = problems(message)
    for line in found:
        print(f'commit message: {line}', file=sys.stderr)
    return 1 if found else 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
