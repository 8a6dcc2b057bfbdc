"""The live view advertises the log's channels to a Foxglove client on 127.0.0.1."""

from __future__ import annotations

import json

import numpy as np
import pytest
from websockets.sync import client as websockets
from websockets.typing import Subprotocol

from core.camera import Intrinsics
from core.frames import Frame
from logbook.live import LiveView


def test_live_view_advertises_json_and_image_channels_to_a_client() -> None:
    live = LiveView(0)
    try:
        task = {
            "t_s": 0.0,
            "task_id": 1,
            "kind": "clear",
            "target": None,
            "state": "requested",
            "reason": None,
        }
        live.write("/task", task, 0.0)
        k = Intrinsics()
        frame = Frame(
            color=np.zeros((k.height, k.width, 3), np.uint8),
            depth_m=np.ones((k.height, k.width), np.float32),
            intrinsics=k,
            T_shelf_cam=np.eye(4),
            t_s=0.0,
            seq=1,
        )
        live.write_frame(frame)
        topics: set[str] = set()
        with websockets.connect(
            f"ws://127.0.0.1:{live.port}", subprotocols=[Subprotocol("foxglove.sdk.v1")]
        ) as ws:
            for _ in range(10):
                msg = ws.recv(timeout=5)
                if isinstance(msg, str):
                    data = json.loads(msg)
                    if data.get("op") == "advertise":
                        topics |= {c["topic"] for c in data["channels"]}
                if {"/task", "/hal/camera/color"} <= topics:
                    break
        assert {"/task", "/hal/camera/color"} <= topics
    finally:
        live.close()


def test_live_view_refuses_a_bad_port() -> None:
    with pytest.raises(ValueError, match="port"):
        LiveView(70000)
