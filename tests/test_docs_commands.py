"""Every command line the README and the docs show is checked against the code.

Each line of a code block, and each command in running text (`` `aeropend …` ``):

- ``aeropend …``: a concrete line is parsed by the real parser (``build_parser``); a
  synopsis (``[--opt X]``, ``A|B``, upper-case placeholders) must name a subcommand that
  exists and only options it has.
- ``ros2 run PKG EXE --ros-args -p NAME:=VALUE …``: the executable is installed, the node
  declares NAME, and VALUE (read as YAML, as rcl reads it) is one its Spec accepts.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / 'docs'
INSTALL = ROOT / 'ros2_ws' / 'install'
FENCE = re.compile(r'^\s*(```+|~~~+)')


def documents() -> list[Path]:
    """README.md and every Markdown page under docs/ (not the build)."""
    pages = sorted(p for p in DOCS.rglob('*.md') if '_build' not in p.parts)
    return [ROOT / 'README.md', *pages]


def command_lines(text: str) -> list[tuple[int, str]]:
    """(line number, command) of each line in a code block, continuations joined.

    A line ending in a backslash continues on the next; so does a synopsis line that the
    next, indented, line carries on with ``[`` (``aeropend scenario NAME …`` over three).
    Comments after `` #`` are dropped.
    """
    out: list[tuple[int, str]] = []
    fenced = False
    pending: tuple[int, str] | None = None
    for number, raw in enumerate(text.splitlines(), 1):
        if FENCE.match(raw):
            fenced = not fenced
            if pending:
                out.append(pending)
                pending = None
            continue
        if not fenced:
            continue
        line = re.sub(r'(^|\s)#\s.*$', '', raw).rstrip()
        if pending and (pending[1].endswith('\\') or re.match(r'\s+\[', line)):
            pending = (pending[0], pending[1].rstrip('\\').rstrip() + ' ' + line.strip())
            continue
        if pending:
            out.append(pending)
        pending = (number, line.strip()) if line.strip() else None
    if pending:
        out.append(pending)
    return [(n, c.removeprefix('$ ')) for n, c in out]


def _is_synopsis(words: list[str]) -> bool:
    return any(
        '[' in w or ']' in w or '|' in w or '...' in w or re.fullmatch(r'[A-Z][A-Z0-9_.]*', w)
        for w in words
    )


def _subparsers(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def check_aeropend(command: str, synopsis: bool = False) -> str | None:
    """Return why ``command`` (a line starting with ``aeropend``) is wrong, or None.

    ``synopsis``: check it as one (a command named in running text often leaves out what
    it needs, as in "`aeropend metrics` reads any bag").
    """
    from aeropend_bringup.cli import build_parser

    words = shlex.split(command)[1:]
    parser = build_parser()
    if not synopsis and not _is_synopsis(words):
        try:
            with (
                contextlib.redirect_stdout(io.StringIO()),
                contextlib.redirect_stderr(io.StringIO()),
            ):
                parser.parse_args(words)
        except SystemExit as exc:
            if exc.code:  # (0: --help)
                return f'the parser refuses it: aeropend {" ".join(words)}'
        return None
    # a synopsis: walk the subcommands, then check every option it names
    path = []
    while words and not words[0].startswith('-') and _subparsers(parser):
        choices = _subparsers(parser)
        if words[0] not in choices:
            return f'no subcommand {words[0]!r} after {["aeropend", *path]}'
        parser = choices[words[0]]
        path.append(words.pop(0))
    known = {s for a in parser._actions for s in a.option_strings}
    for w in words:
        for option in re.findall(r'(?<![\w-])(--?[a-zA-Z][\w-]*)', w):
            if option not in known:
                return f'aeropend {" ".join(path)} has no option {option}'
    return None


def executables() -> set[tuple[str, str]]:
    """(package, executable) of every installed executable."""
    return {(p.parts[-2], p.name) for p in INSTALL.glob('*/lib/*/*') if p.is_file()}


def check_ros2_run(command: str, nodes, installed) -> str | None:
    """Return why a ``ros2 run`` line is wrong, or None."""
    from aeropend_bringup.interface import ROS_PARAMETERS, all_nodes

    words = shlex.split(command)
    if len(words) < 4:
        return 'ros2 run needs a package and an executable'
    package, executable = words[2], words[3]
    if _is_synopsis([package, executable]):
        return None  # (ros2 run PACKAGE EXECUTABLE)
    if (package, executable) not in installed:
        return f'no executable {executable!r} in package {package!r}'
    by_executable = {(i[0], i[1]): name for name, i in all_nodes().items()}
    if executable == 'graph' and package == 'aeropend_control':
        hosted = [nodes[n] for n in nodes if n in all_nodes() and n not in ('replay', 'bridge')]
        params: dict = {}
        for n in hosted:
            params.update(n.params)
        own = {'nodes'}
    else:
        node = nodes.get(by_executable.get((package, executable)))
        if node is None:
            return f'{package}/{executable} is not a node the docs know of'
        params, own = node.params, set()
    for i, word in enumerate(words):
        if word != '-p' or i + 1 >= len(words):
            continue
        name, sep, text = words[i + 1].partition(':=')
        if not sep:
            return f'-p {words[i + 1]}: not NAME:=VALUE'
        value = yaml.safe_load(text)
        if name in ROS_PARAMETERS:
            if not isinstance(value, bool):
                return f'{name} is a bool, got {text!r}'
        elif name in own:
            from aeropend_control.nodes import NODES

            if not isinstance(value, list) or not set(value) <= set(NODES):
                return f'nodes must name nodes of {list(NODES)}, got {text!r}'
        elif name not in params:
            return f'{package}/{executable} declares no parameter {name!r}'
        else:
            reason = params[name].reason(value)
            if reason:
                return f'{package}/{executable}: {reason}'
    return None


@pytest.fixture(scope='module')
def nodes():
    from aeropend_bringup.interface import read_all

    return read_all()


#: a command in running text: `aeropend reindex BAG`
INLINE = re.compile(r'(?<!`)`((?:aeropend|ros2 run) [^`\n]+)`(?!`)')


def _lines(prefix: str):
    """(where, command, in running text) of every command starting with ``prefix``."""
    for doc in documents():
        text = doc.read_text()
        for number, command in command_lines(text):
            if command.startswith(prefix):
                yield f'{doc.relative_to(ROOT)}:{number}', command, False
        for m in INLINE.finditer(text):
            if m.group(1).startswith(prefix):
                number = text.count('\n', 0, m.start()) + 1
                yield f'{doc.relative_to(ROOT)}:{number}', m.group(1), True


def test_every_aeropend_line_parses():
    lines = list(_lines('aeropend '))
    assert len(lines) > 20  # (the README and docs show dozens: none may be missed)
    wrong = [f'{where}: {why}' for where, c, inline in lines if (why := check_aeropend(c, inline))]
    assert not wrong, '\n'.join(wrong)


def test_every_ros2_run_line_names_what_the_node_declares(nodes):
    installed = executables()
    lines = list(_lines('ros2 run '))
    assert len(lines) > 10
    wrong = [
        f'{where}: {why}' for where, c, _ in lines if (why := check_ros2_run(c, nodes, installed))
    ]
    assert not wrong, '\n'.join(wrong)


def test_the_checks_catch_what_is_wrong(nodes):
    """The checkers fail on the mistakes they are there for."""
    installed = executables()
    ok = 'ros2 run aeropend_plant plant --ros-args -p use_sim_time:=true -p substeps:=20'
    assert check_ros2_run(ok, nodes, installed) is None
    assert 'no parameter' in check_ros2_run(ok.replace('substeps', 'sub_steps'), nodes, installed)
    assert '>= 1' in check_ros2_run(ok.replace('substeps:=20', 'substeps:=0'), nodes, installed)
    assert 'one of' in check_ros2_run(
        'ros2 run aeropend_control hinf --ros-args -p design:=nonesuch', nodes, installed
    )
    assert 'no executable' in check_ros2_run('ros2 run aeropend_plant plants', nodes, installed)
    assert check_aeropend('aeropend metrics out/bag --json') is None
    assert 'refuses' in check_aeropend('aeropend metrics out/bag --jsn')
    assert 'no option --jsn' in check_aeropend('aeropend metrics BAG [--jsn]')
    assert 'no subcommand' in check_aeropend('aeropend metric BAG [--json]')
