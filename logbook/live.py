"""The live view: the log's channels, as they are written, to a Foxglove WebSocket server.

Binds 127.0.0.1 only (a view for the cell's own screen or an SSH tunnel, never the
network). JSON topics carry the same JSON schemas as the log; colour frames go as
``foxglove.CompressedImage`` (JPEG) and perceived scenes as ``foxglove.SceneUpdate``,
so Foxglove's panels work with no plugin. Open it in Foxglove with
"Open connection" -> ``ws://127.0.0.1:PORT``.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

from core.frames import Frame
from core.scene import Scene
from logbook import topics, wellknown
from logbook.errors import LogbookConfigError


class LiveView:
    """A Foxglove WebSocket server on 127.0.0.1 carrying the shift's channels."""

    def __init__(self, port: int = 8765, *, jpeg_quality: int = 80) -> None:
        if not 0 <= port <= 65535:
            raise LogbookConfigError(f"live view port must be within 0-65535, got {port}")
        import foxglove

        self._fg = foxglove
        self._ctx = foxglove.Context()
        self._server = foxglove.start_server(
            name="shelfmate", host="127.0.0.1", port=port, context=self._ctx
        )
        self.port = int(self._server.port)
        self._channels: dict[str, Any] = {}
        self._jpeg_quality = jpeg_quality

    def _channel(self, topic: str, json_schema: Mapping[str, Any] | None = None) -> Any:
        ch = self._channels.get(topic)
        if ch is not None:
            return ch
        fg = self._fg
        if topic in topics.WELL_KNOWN:
            name, encoding, data = wellknown.schema(topics.WELL_KNOWN[topic])
            schema = fg.Schema(name=name, encoding=encoding, data=data)
            ch = fg.Channel(topic, schema=schema, message_encoding="protobuf", context=self._ctx)
        else:
            if topic in topics.SCHEMAS:
                name, sch = topics.SCHEMAS[topic]
            else:
                sch = dict(json_schema or {"type": "object"})
                name = str(sch.get("title") or "shelfmate" + topic.replace("/", "."))
            schema = fg.Schema(name=name, encoding="jsonschema", data=json.dumps(sch).encode())
            ch = fg.Channel(topic, schema=schema, message_encoding="json", context=self._ctx)
        self._channels[topic] = ch
        return ch

    def write(
        self,
        topic: str,
        payload: Mapping[str, Any],
        t_s: float,
        *,
        schema: Mapping[str, Any] | None = None,
    ) -> None:
        data = json.dumps(payload, default=repr).encode()
        self._channel(topic, schema).log(data, log_time=int(t_s * 1e9))

    def write_frame(self, frame: Frame) -> None:
        jpg = wellknown.encode_color(frame.color, self._jpeg_quality)
        msg = wellknown.compressed_image(jpg, "jpeg", frame.t_s, "camera")
        self._channel(topics.CAMERA_COLOR).log(msg, log_time=int(frame.t_s * 1e9))

    def write_scene(self, topic: str, scene: Scene, t_s: float) -> None:
        self._channel(topic).log(wellknown.scene_update(scene, t_s), log_time=int(t_s * 1e9))

    def close(self) -> None:
        self._server.stop()
