"""Errors of the file system in one line: what a command line prints for an OSError.

ROS-free: the bag package, the scenario runner and the CLI all report OSErrors this way.
"""

from __future__ import annotations

import os
from pathlib import Path


def os_error_reason(exc: OSError) -> str:
    """Why an OSError happened, in a few words.

    The operating system's text, except where it misleads: creating ``a/b/c`` when ``a``
    is a regular file fails with "Not a directory" or "File exists", so the file is named.

    Parameters
    ----------
    exc : OSError
        The error.

    Returns
    -------
    str
        The reason, without the path.
    """
    reason = exc.strerror or str(exc)
    if exc.filename is not None and isinstance(exc, (NotADirectoryError, FileExistsError)):
        path = Path(os.fsdecode(exc.filename))
        for candidate in (path, *path.parents):
            try:
                if candidate.exists():
                    if not candidate.is_dir():
                        return (
                            'exists and is not a folder'
                            if candidate == path
                            else f'{candidate} is a file, not a folder'
                        )
                    break
            except OSError:
                break
    return reason


def os_error_text(exc: OSError) -> str:
    """``'<path>: <reason>'`` for an OSError: what the command line prints.

    Parameters
    ----------
    exc : OSError
        The error; without a file name only the reason is returned.

    Returns
    -------
    str
        One line.
    """
    if exc.filename is None:
        return os_error_reason(exc)
    return f'{os.fsdecode(exc.filename)}: {os_error_reason(exc)}'
