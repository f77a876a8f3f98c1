"""A test client of the Foxglove WebSocket protocol (ws-protocol v1, the spec behind both
``foxglove.websocket.v1`` and the SDK's ``foxglove.sdk.v1``), on the ``websockets``
library: what Foxglove does when it connects to a ROS robot, reduced to what a test reads.

Text frames are JSON (``serverInfo``, ``advertise``, ``status``...); binary frames with
opcode 1 are message data: ``u32 subscription id, u64 log time (ns), payload`` (little
endian), the payload being the message in its channel's encoding (here CDR).
"""

from __future__ import annotations

import asyncio
import json
import re
import struct
import threading
import time
from dataclasses import dataclass, field

import websockets

#: offered as Foxglove's clients do: the protocol's first name, then the SDK's
SUBPROTOCOLS = ['foxglove.websocket.v1', 'foxglove.sdk.v1']
MESSAGE_DATA = 0x01


@dataclass
class Session:
    subprotocol: str | None = None
    server_info: dict | None = None
    channels: dict[int, dict] = field(default_factory=dict)  # id -> advertised channel
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic ->
    statuses: list[dict] = field(default_factory=list)
    subscribed: set[str] = field(default_factory=set)  # topics asked for
    closed_by_server: bool = False

    def channel(self, topic: str) -> dict:
        (c,) = [c for c in self.channels.values() if c['topic'] == topic]
        return c


async def _session(
    url: str, topics: set[str] | None, out: Session, stop: threading.Event, connect_timeout: float
) -> None:
    deadline = time.monotonic() + connect_timeout
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.05)
    subscribed: dict[int, str] = {}
    async with ws:
        out.subprotocol = ws.subprotocol
        while not stop.is_set():
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.1)
            except TimeoutError:
                continue
            except websockets.ConnectionClosed:
                out.closed_by_server = True
                return
            if isinstance(frame, str):
                doc = json.loads(frame)
                if doc['op'] == 'serverInfo':
                    out.server_info = doc
                elif doc['op'] == 'advertise':
                    wanted = []
                    for c in doc['channels']:
                        out.channels[c['id']] = c
                        if topics is None or c['topic'] in topics:
                            subscribed[c['id']] = c['topic']  # subscription id = channel id
                            wanted.append({'id': c['id'], 'channelId': c['id']})
                    if wanted:
                        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': wanted}))
                        out.subscribed.update(subscribed[w['id']] for w in wanted)
                elif doc['op'] == 'status':
                    out.statuses.append(doc)
                    # foxglove-sdk 0.30.3 sends an advertisement before it records the
                    # channel as advertised to this client (ConnectedClient::
                    # advertise_channels): a subscription that answers it at once can be
                    # refused as "Unknown channel ID"; asked again, it is taken
                    m = re.search(r'Unknown channel ID: (\d+)', doc['message'])
                    if m and int(m.group(1)) in subscribed:
                        await ws.send(
                            json.dumps(
                                {
                                    'op': 'subscribe',
                                    'subscriptions': [
                                        {'id': int(m.group(1)), 'channelId': int(m.group(1))}
                                    ],
                                }
                            )
                        )
            elif frame[0] == MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from('<IQ', frame, 1)
                out.messages.setdefault(subscribed[sub_id], []).append((log_time, frame[13:]))


class Client:
    """Connects (retrying until ``connect_timeout``) in a thread of its own, subscribes to
    every advertised channel of ``topics`` (None: all), and collects until the server
    closes or :meth:`close`."""

    def __init__(self, url: str, topics=None, connect_timeout: float = 30.0) -> None:
        self.session = Session()
        self.error: BaseException | None = None
        self._stop = threading.Event()

        def main() -> None:
            try:
                asyncio.run(
                    _session(
                        url,
                        None if topics is None else set(topics),
                        self.session,
                        self._stop,
                        connect_timeout,
                    )
                )
            except BaseException as exc:  # said by wait()/close()
                self.error = exc

        self._thread = threading.Thread(target=main, daemon=True)
        self._thread.start()

    def wait(self, condition, timeout: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.error is not None:
                raise self.error
            if condition(self.session):
                return True
            time.sleep(0.01)
        return False

    def close(self, timeout: float = 10.0) -> Session:
        self._stop.set()
        self._thread.join(timeout)
        if self.error is not None:
            raise self.error
        return self.session
