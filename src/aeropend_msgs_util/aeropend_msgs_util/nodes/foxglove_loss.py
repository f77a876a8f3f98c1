"""What the Foxglove server drops for a slow client, said (ROS-free).

foxglove-sdk 0.30.3 keeps ``message_backlog_size`` outgoing messages per client and drops
the oldest when a client reads more slowly than the graph publishes. Its Python API has
no count of those drops and no per-client send path; the one signal it gives is a log
record of its Rust server, forwarded to Python's ``logging`` once the SDK's logging is
on: ``outbox for client <address> full`` (logger
``foxglove.websocket.connected_client.send_lossy``), when a client's queue first
overflows. It names the client, but it is not a count: the SDK logs it once for a run of
drops (measured: once in 311 238 messages to a client that never read), so what the
bridge can say is *which* clients lost messages and how many times their queue
overflowed, not how many messages each lost.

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
    """Per-client overflow reports of the SDK's server (``emit`` runs in the SDK's
    thread: it only records; :meth:`new` hands them to the node's thread).
    """

    def __init__(self) -> None:
        super().__init__(level=logging.INFO)
        self.by_client: Counter[str] = Counter()
        self._new: list[str] = []
        self._mutex = threading.Lock()

    def emit(self, record: logging.LogRecord) -> None:
        m = _FULL.search(record.getMessage())
        if m:
            with self._mutex:
                self.by_client[m.group(1)] += 1
                self._new.append(m.group(1))

    def new(self) -> list[str]:
        """Clients (addresses) reported since the last call."""
        with self._mutex:
            out, self._new = self._new, []
        return out

    def counts(self) -> dict[str, int]:
        with self._mutex:
            return dict(self.by_client)


def watch_outboxes() -> OutboxOverflows:
    """Turn the SDK's logging on (INFO: it must be before a server starts, and only the
    first call in a process counts) and listen to its overflow records.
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
    logging.getLogger(LOGGER).removeHandler(handler)
