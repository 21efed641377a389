"""The mission log's channels, live: a Foxglove WebSocket server (foxglove-sdk) beside the MCAP file.

    live = LiveView(port=8765)                  # loopback by default
    MissionLog(path, mirror=live)               # every message written is also published live
    ...
    live.close()

Each channel of ``logs.schemas.CHANNELS`` is advertised with the same topic, JSON encoding and
schema (name and JSON schema) as in the file, so the layout shipped in ``logs/foxglove_layout.json``
works for both: open ``ws://127.0.0.1:PORT`` in Foxglove (Open connection → Foxglove WebSocket).
Messages carry the vehicle-clock time as their log time. The server runs on its own context, so
two missions in one process do not see each other's channels.
"""
from __future__ import annotations

import foxglove
from foxglove import Channel, Context, Schema

from logs.schemas import CHANNELS


class LiveView:
    """A Foxglove WebSocket server publishing the mission log's channels."""

    def __init__(self, port: int = 8765, host: str = "127.0.0.1", name: str = "curiosity") -> None:
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ValueError(f"the Foxglove port must be an integer in 0..65535, got {port!r}")
        self.context = Context()
        import json
        self._channels = {
            spec.topic: Channel(spec.topic, message_encoding="json", context=self.context,
                                schema=Schema(name=spec.schema_name, encoding="jsonschema",
                                              data=json.dumps(spec.schema).encode()))
            for spec in CHANNELS.values()}
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        self.port = self.server.port
        self.published = {topic: 0 for topic in self._channels}

    def publish(self, topic: str, t_ns: int, data: bytes) -> None:
        """One message (its JSON bytes, as written to the file) on ``topic``."""
        self._channels[topic].log(data, log_time=t_ns)
        self.published[topic] += 1

    def close(self) -> None:
        self.server.stop()
        for channel in self._channels.values():
            channel.close()
