"""A minimal Foxglove WebSocket protocol client for tests (what the Foxglove app does).

Written from the protocol's spec (foxglove/ws-protocol ``docs/spec.md``): the client offers
the subprotocols ``foxglove.sdk.v1`` (what foxglove-sdk 0.30 servers accept; the Foxglove app
offers it too) and ``foxglove.websocket.v1``; the server sends ``serverInfo`` then
``advertise`` (JSON text frames with ``channels``: id, topic, encoding, schemaName, schema,
schemaEncoding); the client
sends ``subscribe`` with its own subscription ids; each message arrives as a binary frame:
opcode 0x01, uint32 subscription id, uint64 log time (ns), payload (little endian).
"""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass, field
from typing import Any

from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01
TIME = 0x02
_HEADER = struct.Struct("<BIQ")


@dataclass
class FoxgloveClient:
    """Connects, keeps the advertised channels, subscribes, collects messages by topic."""

    url: str
    ws: ClientConnection | None = None
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[int, dict[str, Any]] = field(default_factory=dict)  # by channel id
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # topic ->
    times: list[int] = field(default_factory=list)
    _subscriptions: dict[int, int] = field(default_factory=dict)  # subscription -> channel
    _connection: Any = None

    def __enter__(self) -> FoxgloveClient:
        self._connection = connect(self.url, subprotocols=SUBPROTOCOLS, max_size=None,
                                   open_timeout=10)
        self.ws = self._connection.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.ws is not None:
            self._connection.__exit__(None, None, None)
            self.ws = None

    def poll(self, timeout_s: float) -> None:
        """Read whatever arrives within ``timeout_s`` (advertisements, data, time)."""
        assert self.ws is not None
        deadline = time.monotonic() + timeout_s
        while (left := deadline - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return
            self._take(frame)

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            message = json.loads(frame)
            if message["op"] == "serverInfo":
                self.server_info = message
            elif message["op"] == "advertise":
                self.channels.update({c["id"]: c for c in message["channels"]})
            return
        opcode = frame[0]
        if opcode == MESSAGE_DATA:
            _, sub_id, log_time = _HEADER.unpack_from(frame)
            topic = self.channels[self._subscriptions[sub_id]]["topic"]
            self.messages.setdefault(topic, []).append((log_time, bytes(frame[_HEADER.size:])))
        elif opcode == TIME:
            self.times.append(struct.unpack_from("<Q", frame, 1)[0])

    def subscribe_all(self) -> None:
        """Subscribe to every advertised channel not subscribed yet."""
        assert self.ws is not None
        new = [cid for cid in self.channels if cid not in self._subscriptions.values()]
        subs = []
        for cid in new:
            sub_id = len(self._subscriptions) + 1
            self._subscriptions[sub_id] = cid
            subs.append({"id": sub_id, "channelId": cid})
        if subs:
            self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def by_topic(self) -> dict[str, dict[str, Any]]:
        """The advertised channels by topic."""
        return {c["topic"]: c for c in self.channels.values()}
