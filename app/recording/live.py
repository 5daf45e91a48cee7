"""The live session for the Foxglove app: foxglove-sdk's WebSocket server in the recorder.

The recorder child already encodes every message of the log; with a :class:`LiveSpec` it
also logs them to a Foxglove WebSocket server (``foxglove.start_server``, protocol
``foxglove.websocket.v1``) on its own :class:`foxglove.Context`, so the Foxglove app
(Open connection -> Foxglove WebSocket, ``ws://HOST:8765``) shows the same channels, with
the same schemas, as the log. The server lives as long as its log: a new log (Reset in the
console) starts a new server on the same port, and the Foxglove app reconnects.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

from app.errors import RecordingError

DEFAULT_PORT = 8765
"""The Foxglove WebSocket server's documented default port."""
BIND_WAIT_S = 10.0
"""How long a new server waits for its port (the previous log's server closing) [s]."""


class LiveSpec(NamedTuple):
    """Where the live stream is served."""

    host: str
    """Bind address (the console's host)."""
    port: int = DEFAULT_PORT
    """TCP port (0: any free port; ProcessRecorder.live_port tells which)."""


class LiveStream:
    """A Foxglove WebSocket server and one channel per topic (created on first use)."""

    def __init__(self, spec: LiveSpec, name: str = "mgemu") -> None:
        import foxglove

        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._channels: dict[str, Any] = {}
        deadline = time.monotonic() + BIND_WAIT_S
        while True:
            try:
                self._server = foxglove.start_server(
                    name=name, host=spec.host, port=spec.port, context=self._ctx
                )
                break
            except RuntimeError as exc:  # the port is still held (previous log's server)
                if time.monotonic() > deadline:
                    raise RecordingError(
                        f"Foxglove live stream: cannot serve on {spec.host}:{spec.port}: {exc}"
                    ) from None
                time.sleep(0.2)
        self.port: int = int(self._server.port)

    def channel(self, topic: str, schema_name: str, encoding: str, schema_data: bytes) -> None:
        """Advertise ``topic`` (call once per topic, before its first message)."""
        schema = self._fg.Schema(name=schema_name, encoding=encoding, data=schema_data)
        self._channels[topic] = self._fg.Channel(
            topic, message_encoding=encoding, schema=schema, context=self._ctx
        )

    def log(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Send one encoded message to the subscribed clients (none: nearly free)."""
        ch = self._channels[topic]
        if ch.has_sinks():
            ch.log(data, log_time=log_time_ns)

    def close(self) -> None:
        """Stop the server (frees the port)."""
        self._server.stop()
