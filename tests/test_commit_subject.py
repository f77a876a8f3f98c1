"""The commit-msg hook (.githooks/commit_subject.py): subjects of 72 characters or fewer."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HOOK = ROOT / '.githooks' / 'commit_subject.py'


def _run(tmp_path: Path, message: str) -> subprocess.CompletedProcess:
    path = tmp_path / 'COMMIT_EDITMSG'
    path.write_text(message, encoding='utf-8')
    return subprocess.run(
        [sys.executable, str(HOOK), str(path)], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize(
    'message',
    [
        'x' * 72 + '\n',
        'hinf: one subject line\n\nThe details, in a body as long as it needs to be. ' * 3,
        '# Please enter the commit message for your changes.\n' + 'x' * 72 + '\n\nbody\n',
        # characters, not bytes: 72 of them in UTF-8's two-byte range
        'γ' * 72 + '\n',
        '',
    ],
)
def test_a_subject_of_72_characters_or_fewer_passes(tmp_path, message):
    done = _run(tmp_path, message)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ''


def test_a_subject_of_73_characters_is_refused_with_its_length(tmp_path):
    done = _run(tmp_path, 'x' * 73 + '\n\nbody\n')
    assert done.returncode == 1
    assert done.stderr.strip() == (
        'commit message: subject is 73 characters, over 72: '
        'put the details in the body, after a blank line'
    )


def test_a_second_line_that_is_not_blank_is_refused(tmp_path):
    """Git reads up to the first blank line as the subject: two short lines are one long one."""
    done = _run(tmp_path, 'short subject\nand its details right below\n')
    assert done.returncode == 1
    assert 'line 2 is not blank' in done.stderr


def test_comment_lines_are_not_the_subject(tmp_path):
    done = _run(tmp_path, '# ' + 'c' * 100 + '\n\nshort subject\n')
    assert done.returncode == 0, done.stderr


def test_a_missing_message_file_is_one_line(tmp_path):
    done = subprocess.run(
        [sys.executable, str(HOOK), str(tmp_path / 'absent')],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert done.stderr.count('\n') == 1 and 'cannot read' in done.stderr


def test_the_hook_is_in_the_pre_commit_config_at_the_commit_msg_stage():
    import yaml

    config = yaml.safe_load((ROOT / '.pre-commit-config.yaml').read_text())
    assert 'commit-msg' in config['default_install_hook_types']
    hooks = {h['id']: h for repo in config['repos'] for h in repo['hooks']}
    assert all(repo['repo'] == 'local' for repo in config['repos'])  # no network
    assert hooks['commit-subject']['stages'] == ['commit-msg']
    assert 'commit_subject.py' in hooks['commit-subject']['entry']
