"""The bag package's errors, and one-line texts of the errors it meets on the way.

Every problem with a bag reaches the user as one :class:`BagError` line naming the file;
``describe_error`` and ``yaml_problem`` turn a library's exception into that line's tail.
"""

from __future__ import annotations

import struct

import yaml
from mcap.exceptions import EndOfFile


class BagError(ValueError):
    """A bag cannot be written or read; the message names the file and the problem."""


class MessageDefinitionNotFound(LookupError):
    """No ``.msg`` file was found for a message type."""


def describe_error(exc: BaseException) -> str:
    """Describe an exception met reading a file in a few words (a truncated file says so)."""
    if isinstance(exc, (EOFError, struct.error, EndOfFile)):
        detail = f': {exc}' if str(exc) else ''
        return f'unexpected end of file ({type(exc).__name__}{detail})'
    return f'{type(exc).__name__}: {exc}'


def yaml_problem(exc: yaml.YAMLError) -> str:
    """Describe a YAML parser error in one line (its own text spans several, with the source)."""
    mark = getattr(exc, 'problem_mark', None)
    where = f'line {mark.line + 1}, column {mark.column + 1}: ' if mark is not None else ''
    problem = getattr(exc, 'problem', None) or type(exc).__name__
    return f'{where}{problem}'
