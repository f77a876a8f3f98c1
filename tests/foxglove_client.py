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
#: client -> server: a service call request; server -> client: its response
SERVICE_CALL_REQUEST = 0x02
SERVICE_CALL_RESPONSE = 0x03


@dataclass
class Session:
    subprotocol: str | None = None
    local_address: str | None = None  # host:port of this client, as the server names it
    server_info: dict | None = None
    channels: dict[int, dict] = field(default_factory=dict)  # id -> advertised channel
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic ->
    statuses: list[dict] = field(default_factory=list)
    subscribed: set[str] = field(default_factory=set)  # topics asked for
    parameter_values: list[dict] = field(default_factory=list)  # parameterValues answers
    graph_updates: list[dict] = field(default_factory=list)  # connectionGraphUpdate
    services: dict[str, dict] = field(default_factory=dict)  # name -> advertised service
    service_responses: dict[int, bytes] = field(default_factory=dict)  # call id -> payload
    service_failures: dict[int, str] = field(default_factory=dict)  # call id -> message
    closed_by_server: bool = False

    def channel(self, topic: str) -> dict:
        (c,) = [c for c in self.channels.values() if c['topic'] == topic]
        return c


async def _session(
    url: str,
    topics: set[str] | None,
    out: Session,
    stop: threading.Event,
    connect_timeout: float,
    outbox: asyncio.Queue | None = None,
    started: threading.Event | None = None,
    holder: dict | None = None,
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
    if holder is not None:
        holder['loop'] = asyncio.get_running_loop()
        holder['outbox'] = outbox = asyncio.Queue()
    if started is not None:
        started.set()
    async with ws:
        out.subprotocol = ws.subprotocol
        host, port = ws.local_address[:2]
        out.local_address = f'{host}:{port}'
        while not stop.is_set():
            while outbox is not None and not outbox.empty():
                item = outbox.get_nowait()
                await ws.send(item if isinstance(item, bytes) else json.dumps(item))
            if holder is not None and holder.get('paused'):
                await asyncio.sleep(0.01)  # not reading: the server's queue for us fills
                continue
            try:
                frame = await asyncio.wait_for(ws.recv(), timeout=0.05)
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
                elif doc['op'] == 'parameterValues':
                    out.parameter_values.append(doc)
                elif doc['op'] == 'connectionGraphUpdate':
                    out.graph_updates.append(doc)
                elif doc['op'] == 'advertiseServices':
                    out.services.update({svc['name']: svc for svc in doc['services']})
                elif doc['op'] == 'serviceCallFailure':
                    out.service_failures[doc['callId']] = doc['message']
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
            elif frame[0] == SERVICE_CALL_RESPONSE:
                _service, call, n = struct.unpack_from('<III', frame, 1)
                out.service_responses[call] = frame[13 + n :]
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
        self._started = threading.Event()
        self._holder: dict = {}

        def main() -> None:
            try:
                asyncio.run(
                    _session(
                        url,
                        None if topics is None else set(topics),
                        self.session,
                        self._stop,
                        connect_timeout,
                        started=self._started,
                        holder=self._holder,
                    )
                )
            except BaseException as exc:  # said by wait()/close()
                self.error = exc

        self._thread = threading.Thread(target=main, daemon=True)
        self._thread.start()

    def send(self, item) -> None:
        """Send a JSON op (a dict) or a binary frame (bytes), once connected."""
        if not self._started.wait(60.0):
            raise TimeoutError('not connected')
        self._holder['loop'].call_soon_threadsafe(self._holder['outbox'].put_nowait, item)

    def publish(self, channel_id: int, payload: bytes) -> None:
        """A client message on a channel this client advertised (opcode 1)."""
        self.send(bytes([MESSAGE_DATA]) + struct.pack('<I', channel_id) + payload)

    def call_service(self, name: str, call_id: int, payload: bytes) -> None:
        """A service call request (opcode 2) to an advertised service, in CDR."""
        service = self.session.services[name]
        encoding = b'cdr'
        self.send(
            bytes([SERVICE_CALL_REQUEST])
            + struct.pack('<III', service['id'], call_id, len(encoding))
            + encoding
            + payload
        )

    def pause(self, paused: bool = True) -> None:
        """Stop (or resume) reading frames: what a slow or frozen client does."""
        self._holder['paused'] = paused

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
