"""`allegro-log record --live`: the recorder's Foxglove mirrors served live on Foxglove's WebSocket
protocol (foxglove-sdk's server), while they are written to the file.

Foxglove connects to ws://HOST:PORT (Open connection > Foxglove WebSocket) and sees the same
topics, schemas and messages as in the recording. The server has its own foxglove Context, so
nothing else in the process logs to it, and it binds to 127.0.0.1 unless told otherwise. Messages
for a topic nobody subscribed to cost nothing beyond the check.
"""
from __future__ import annotations

import foxglove

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class LiveView:
    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "allegro-log record"):
        self._ctx = foxglove.Context()
        self._server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx)
        self._channels: dict[str, foxglove.Channel] = {}

    @property
    def port(self) -> int:
        return self._server.port

    def publish(self, mirror, payload: bytes, t_ns: int) -> None:
        """One mirror message (already encoded, as written to the file)."""
        ch = self._channels.get(mirror.topic)
        if ch is None:
            ch = self._channels[mirror.topic] = foxglove.Channel(
                mirror.topic, message_encoding=mirror.message_encoding, context=self._ctx,
                schema=foxglove.Schema(name=mirror.schema_name, encoding=mirror.schema_encoding, data=mirror.schema_data))
        ch.log(payload, log_time=t_ns)

    def close(self) -> None:
        self._server.stop()
