"""`allegro-log record --live`: the recorder's Foxglove mirrors served live on Foxglove's WebSocket
protocol (foxglove-sdk's server), while they are written to the file.

Foxglove connects to ws://HOST:PORT (Open connection > Foxglove WebSocket) and sees the same
topics, schemas and messages as in the recording. The server has its own foxglove Context, so
nothing else in the process logs to it, and it binds to 127.0.0.1 unless told otherwise. Messages
for a topic nobody subscribed to cost nothing beyond the check. A latched mirror (the hand's
meshes, sent once per recording) is sent again whenever a client subscribes to its topic, so a
client that connects later still gets it.
"""
from __future__ import annotations

import threading

import foxglove

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765


class _Resend(foxglove.ServerListener):
    def __init__(self, view: "LiveView"):
        self._view = view

    def on_subscribe(self, client, channel) -> None:
        self._view.resend(channel.topic)


class LiveView:
    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, name: str = "allegro-log record"):
        self._ctx = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        self._latched: dict[str, tuple[bytes, int]] = {}   # topic -> (payload, log time) of its last latched message
        self._lock = threading.Lock()
        self._server = foxglove.start_server(name=name, host=host, port=port, context=self._ctx,
                                             server_listener=_Resend(self))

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
        if mirror.latched:
            with self._lock:
                self._latched[mirror.topic] = (payload, t_ns)
        ch.log(payload, log_time=t_ns)

    def resend(self, topic: str) -> None:
        """The latched message of `topic` again (to every subscriber: it replaces itself)."""
        with self._lock:
            latched = self._latched.get(topic)
        if latched is not None:
            self._channels[topic].log(latched[0], log_time=latched[1])

    def close(self) -> None:
        self._server.stop()
