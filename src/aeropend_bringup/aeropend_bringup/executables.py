"""The ``aeropend`` command's entry point (see ``aeropend_msgs_util.entry``).

Ctrl-C during the CLI's imports stops it in one line, with exit code 130.
"""

from aeropend_msgs_util.entry import main_of

aeropend = main_of('aeropend_bringup.cli', interrupted=130)
