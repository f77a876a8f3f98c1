"""What the Foxglove server drops for a slow client, said (ROS-free).

The SDK keeps ``message_backlog_size`` outgoing messages per client and drops the oldest
when a client reads too slowly. It gives no count of those drops, only a log record
(``outbox for client <address> full``) once per run of drops. So the bridge says *which*
clients lost messages and how many times their queue overflowed, not how many messages
each lost (the SDK's behaviour and figures: docs/notes/foxglove-bridge.md).

:class:`OutboxOverflows` collects those records; the bridge says each new one to the
clients (a status message) and counts them per client on ``diagnostics``.
"""

from __future__ import annotations

import logging
import re
import threading
from collections import Counter

import foxglove

#: the SDK's logger of its lossy per-client send
LOGGER = 'foxglove.websocket.connected_client.send_lossy'
_FULL = re.compile(r'outbox for client (\S+) full')


class OutboxOverflows(logging.Handler):
    """Per-client overflow reports of the SDK's server: a :mod:`logging` handler.

    ``emit`` runs in the SDK's thread and only records; :meth:`new` hands the reports to
    the node's thread.
    """

    def __init__(self) -> None:
        super().__init__(level=logging.INFO)
        self.by_client: Counter[str] = Counter()
        self._new: list[str] = []
        self._mutex = threading.Lock()

    def emit(self, record: logging.LogRecord) -> None:
        """Record an overflow report (the SDK's thread); other records are ignored."""
        m = _FULL.search(record.getMessage())
        if m:
            with self._mutex:
                self.by_client[m.group(1)] += 1
                self._new.append(m.group(1))

    def new(self) -> list[str]:
        """Return the clients (addresses) reported since the last call."""
        with self._mutex:
            out, self._new = self._new, []
        return out

    def counts(self) -> dict[str, int]:
        """Return ``{client address: overflows reported}``."""
        with self._mutex:
            return dict(self.by_client)


def watch_outboxes() -> OutboxOverflows:
    """Turn the SDK's logging on and listen to its overflow records.

    The level is INFO. It must be set before a server starts, and only the first call in
    a process counts.

    Returns
    -------
    OutboxOverflows
        The handler; :func:`unwatch` removes it.
    """
    handler = OutboxOverflows()
    logger = logging.getLogger(LOGGER)
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    # the SDK's other records stay as quiet as before its logging was on
    logging.getLogger('foxglove').propagate = False
    foxglove.set_log_level('INFO')
    return handler


def unwatch(handler: OutboxOverflows) -> None:
    """Stop listening with ``handler`` (the SDK's logging stays on)."""
    logging.getLogger(LOGGER).removeHandler(handler)
