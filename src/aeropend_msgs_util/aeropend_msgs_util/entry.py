"""Console-script entry points that stop quietly on Ctrl-C from their first instant.

A node's module imports rclpy, numpy, scipy and python-control before its ``main()``
installs the signal handling of ``runtime.spin.run_nodes``. The executables therefore
start from this module, which imports nothing heavy: :func:`main_of` imports the node's
module and runs its ``main()`` with KeyboardInterrupt caught around both, and says in one
line that it stopped. Not covered: the Python start-up and the console script's own
imports before it, a few milliseconds. Why and the figures: docs/notes/node-runtime.md.
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable


def main_of(module: str, interrupted: int = 0) -> Callable[[], int]:
    """Make a ``main()`` that imports ``module`` on call and runs its ``main()``.

    A Ctrl-C while it imports or runs is one line on stderr and exit ``interrupted``.

    Parameters
    ----------
    module : str
        The module whose ``main()`` it runs, imported only when called.
    interrupted : int
        The exit code after a Ctrl-C: 0 for the nodes (they stop on Ctrl-C with 0, as
        they do once running), 130 for a command line tool (as a shell's).

    Returns
    -------
    callable
        ``main() -> int``, for a console script.
    """

    def main() -> int:
        try:
            return importlib.import_module(module).main()
        except KeyboardInterrupt:
            name = os.path.basename(sys.argv[0]) or module
            print(f'[INFO] {name}: interrupted while starting: stopped', file=sys.stderr)
            return interrupted

    main.__doc__ = f'``{module}.main()``, stopping quietly on Ctrl-C.'
    return main
