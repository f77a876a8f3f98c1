"""Console-script entry points that stop quietly on Ctrl-C from their first instant.

A node's module imports rclpy, numpy, scipy and python-control: half a second to seconds
of imports before its ``main()`` installs the signal handling of ``spin.run_nodes``. A
Ctrl-C in that time raised ``KeyboardInterrupt`` out of an import: a traceback and exit
-2 (issue 25: 4 of 50 rounds of ``benchmarks/sigint_stops.py`` on a busy machine). The
executables therefore start from this module, which imports nothing heavy: it imports
the node's module and runs its ``main()`` with the interrupt caught around both, and
says in one line that it stopped. (What it cannot cover is the Python start-up and the
console script's own ``importlib.metadata`` import before it, a few milliseconds.)
"""

from __future__ import annotations

import importlib
import os
import sys
from collections.abc import Callable


def main_of(module: str, interrupted: int = 0) -> Callable[[], int]:
    """The ``main`` of ``module``, imported on call; a Ctrl-C while it imports or runs
    is one line on stderr and exit ``interrupted`` (0: the nodes stop on Ctrl-C with 0,
    as they do once running; 130 for a command line tool, as a shell's).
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
