"""Foxglove well-known messages, built and encoded with foxglove-sdk (protobuf).

- camera images -> ``foxglove.CompressedImage``: colour as JPEG, depth as a 16-bit PNG
  of millimetres (0 = no depth);
- a :class:`core.scene.Scene` -> ``foxglove.SceneUpdate``: one entity per box (a cube
  with the box's size, pose and palette colour, and its id as a text label) and one for
  the shelf's boards, in frame ``shelf``; every update first deletes all entities, so
  boxes that left the shelf disappear;
- a line of text -> ``foxglove.Log`` (the Log panel).

Also :func:`decode_image`, the inverse of the image encoders, for the reader and review.
"""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt
from foxglove import messages as fm

from core.scene import PALETTE_RGB, Scene

SHELF_RGBA = (0.30, 0.33, 0.38, 0.6)
BOARD_THICKNESS_M = 0.02
SCENE_FRAME = "shelf"


def schema(name: str) -> tuple[str, str, bytes]:
    """(schema name, schema encoding, FileDescriptorSet) of a foxglove message type."""
    cls = getattr(fm, name.removeprefix("foxglove."))
    s = cls.get_schema()
    return str(s.name), str(s.encoding), bytes(s.data)


def timestamp(t_s: float) -> fm.Timestamp:
    sec = math.floor(t_s)
    return fm.Timestamp(int(sec), min(round((t_s - sec) * 1e9), 999_999_999))


def encode_color(rgb: npt.NDArray[np.uint8], quality: int) -> bytes:
    ok, buf = cv2.imencode(
        ".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise ValueError("JPEG encoding failed")
    return bytes(buf)


def encode_color_png(rgb: npt.NDArray[np.uint8], png_compression: int) -> bytes:
    ok, buf = cv2.imencode(
        ".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, png_compression]
    )
    if not ok:
        raise ValueError("PNG encoding failed")
    return bytes(buf)


def depth_to_mm(depth: npt.NDArray[Any]) -> npt.NDArray[np.uint16]:
    """Metres (float) -> millimetres (uint16), NaN / negative / out of range -> 0."""
    if depth.dtype == np.uint16:
        return depth.astype(np.uint16, copy=False)
    mm: npt.NDArray[np.float32] = np.nan_to_num(
        depth.astype(np.float32) * np.float32(1000.0), nan=0.0, posinf=0.0, neginf=0.0
    )
    mm[(mm < 0) | (mm > 65535)] = 0
    out: npt.NDArray[np.uint16] = np.rint(mm).astype(np.uint16)
    return out


def encode_depth(depth: npt.NDArray[Any], png_compression: int) -> bytes:
    ok, buf = cv2.imencode(
        ".png", depth_to_mm(depth), [cv2.IMWRITE_PNG_COMPRESSION, png_compression]
    )
    if not ok:
        raise ValueError("PNG encoding failed")
    return bytes(buf)


def compressed_image(data: bytes, fmt: str, t_s: float, frame_id: str) -> bytes:
    msg = fm.CompressedImage(timestamp=timestamp(t_s), frame_id=frame_id, data=data, format=fmt)
    return bytes(msg.encode())


def decode_image(payload: dict[str, Any]) -> npt.NDArray[Any]:
    """A decoded CompressedImage payload -> RGB uint8 (jpeg) or depth float32 metres (png).

    Raises:
        ValueError: the image data does not decode.
    """
    data = np.frombuffer(payload["data"], dtype=np.uint8)
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ValueError(f"cannot decode {payload.get('format')!r} image")
    if img.dtype == np.uint16:
        depth: npt.NDArray[np.float32] = img.astype(np.float32) / 1000.0
        depth[img == 0] = np.nan
        return depth
    if img.ndim == 3:
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    return img


def _quat_z(yaw_deg: float) -> fm.Quaternion:
    h = math.radians(yaw_deg) / 2
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(h), w=math.cos(h))


def _cube(
    xyz: tuple[float, float, float],
    size: tuple[float, float, float],
    rgba: tuple[float, float, float, float],
    yaw_deg: float = 0.0,
) -> fm.CubePrimitive:
    return fm.CubePrimitive(
        pose=fm.Pose(
            position=fm.Vector3(x=xyz[0], y=xyz[1], z=xyz[2]), orientation=_quat_z(yaw_deg)
        ),
        size=fm.Vector3(x=size[0], y=size[1], z=size[2]),
        color=fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
    )


def scene_update(scene: Scene, t_s: float, frame_id: str = SCENE_FRAME) -> bytes:
    """A SceneUpdate of cubes: the boxes (id, size, pose, colour) and the shelf's boards."""
    ts = timestamp(t_s)
    shelf = scene.shelf
    boards = [
        _cube(
            (shelf.width / 2, shelf.depth / 2, z - BOARD_THICKNESS_M / 2),
            (shelf.width, shelf.depth, BOARD_THICKNESS_M),
            SHELF_RGBA,
        )
        for z in shelf.boards
    ]
    entities = [fm.SceneEntity(timestamp=ts, frame_id=frame_id, id="shelf", cubes=boards)]
    for b in scene.boxes:
        rgb = PALETTE_RGB.get(b.color, PALETTE_RGB["gray"])
        x, y, z = b.position
        label = fm.TextPrimitive(
            pose=fm.Pose(
                position=fm.Vector3(x=x, y=y - b.size[1] / 2 - 0.01, z=z),
                orientation=fm.Quaternion(w=1.0),
            ),
            billboard=True,
            font_size=14.0,
            scale_invariant=True,
            color=fm.Color(r=1.0, g=1.0, b=1.0, a=1.0),
            text=str(b.id),
        )
        entities.append(
            fm.SceneEntity(
                timestamp=ts,
                frame_id=frame_id,
                id=f"box-{b.id}",
                metadata=[
                    fm.KeyValuePair(key="id", value=str(b.id)),
                    fm.KeyValuePair(key="color", value=b.color),
                    fm.KeyValuePair(key="label", value=str(b.label).lower()),
                ],
                cubes=[_cube(b.position, b.size, (*rgb, 1.0), b.yaw_deg)],
                texts=[label],
            )
        )
    update = fm.SceneUpdate(
        deletions=[fm.SceneEntityDeletion(timestamp=ts, type=fm.SceneEntityDeletionType.All)],
        entities=entities,
    )
    return bytes(update.encode())


_LEVELS = {
    "debug": fm.LogLevel.Debug,
    "info": fm.LogLevel.Info,
    "warning": fm.LogLevel.Warning,
    "error": fm.LogLevel.Error,
}


def log_line(text: str, level: str, name: str, t_s: float) -> bytes:
    msg = fm.Log(timestamp=timestamp(t_s), level=_LEVELS[level], message=text, name=name)
    return bytes(msg.encode())
