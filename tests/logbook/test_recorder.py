"""Recorder, TickRecorder and reader on synthetic shifts."""

from __future__ import annotations

import json
import shutil
import threading
import time
from pathlib import Path

import numpy as np
import py_trees
import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import Writer

from logbook import files, topics
from logbook.errors import (
    LogbookConfigError,
    PayloadError,
    RecorderClosedError,
    RecorderFailedError,
)
from logbook.reader import LogReader, log_info
from logbook.recorder import Recorder, RecorderConfig
from logbook.ticks import TickRecorder
from logbook.wellknown import decode_image
from tests.logbook.shift import SCENE, small_tree, write_shift


@pytest.fixture(autouse=True)
def _fresh_blackboard() -> None:
    py_trees.blackboard.Blackboard.clear()


def _wait_for(predicate: object, timeout_s: float, what: str) -> float:
    """Poll ``predicate`` until true; returns the seconds it took."""
    assert callable(predicate)
    start = time.monotonic()
    while not predicate():
        if time.monotonic() - start > timeout_s:
            raise AssertionError(f"{what} not within {timeout_s} s")
        time.sleep(0.005)
    return time.monotonic() - start


def _readable_messages(path: Path) -> int:
    with path.open("rb") as f:
        n = 0
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                n += 1
        except Exception:  # noqa: BLE001 - any truncation error ends the readable part
            pass
    return n


def test_synthetic_shift_logs_every_tick_once_and_every_channel(tmp_path: Path) -> None:
    shift = write_shift(tmp_path, ticks=60)
    reader = LogReader(shift.recorder.stem_path)
    msgs = list(reader)
    ticks = [m.payload["tick"] for m in msgs if m.topic == topics.TICK]
    assert ticks == list(range(1, 61))
    assert reader.info.complete
    assert set(reader.info.message_counts) == {
        topics.TICK,
        topics.TREE,
        topics.BLACKBOARD,
        topics.CAMERA_COLOR,
        topics.CAMERA_DEPTH,
        topics.ARM_STATE,
        topics.SCENE,
        topics.SCENE_JSON,
        topics.BRG,
        topics.SCHEDULE,
        topics.DIALOGUE,
        topics.FAULTS,
        topics.TASK,
        topics.WORK,
        topics.SHIFT,
        topics.LOG,
    }
    assert reader.info.message_counts[topics.TREE] == 1
    tick = next(m.payload for m in msgs if m.topic == topics.TICK)
    assert [n["name"] for n in tick["nodes"]] == ["root", "a", "choose", "no", "b"]
    assert tick["nodes"][1]["message"] == "count 1"
    tree = next(m.payload for m in msgs if m.topic == topics.TREE)
    by_id = {n["id"]: n for n in tree["nodes"]}
    parents = {
        n["name"]: by_id[n["parent"]]["name"] if n["parent"] else None for n in by_id.values()
    }
    assert parents == {"root": None, "a": "root", "choose": "root", "no": "choose", "b": "choose"}
    assert by_id[tree["nodes"][1]["id"]]["class"] == "Counter"
    entries = [e for m in msgs if m.topic == topics.BLACKBOARD for e in m.payload["entries"]]
    writes = [e for e in entries if e["key"] == "/a_count" and e["activity"] == "WRITE"]
    assert writes[0] == {
        "key": "/a_count",
        "client": "a",
        "activity": "WRITE",
        "previous": 1,
        "current": 2,
    }


def test_tree_structure_is_logged_again_when_a_subtree_is_inserted(tmp_path: Path) -> None:
    tree = small_tree()
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:
        tr = TickRecorder(rec, clock=lambda: 1.0)
        tr.attach(tree)
        tree.tick()
        tree.tick()
        tree.insert_subtree(py_trees.behaviours.Success("late"), tree.root.id, 2)
        tree.tick()
    trees = [m for m in LogReader(rec.stem_path) if m.topic == topics.TREE]
    assert [m.payload["tick"] for m in trees] == [1, 3]
    assert "late" in [n["name"] for n in trees[1].payload["nodes"]]


def test_explicit_tick_info_and_record_mode(tmp_path: Path) -> None:
    tree = small_tree()
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:
        handler = TickRecorder(rec)
        tree.add_post_tick_handler(handler)
        handler.set_tick_info(t_s=12.5, duration_ms=3.25)
        tree.tick()
        tree.post_tick_handlers.remove(handler)
        tree.tick()
        assert handler.record(tree, t_s=13.0, duration_ms=1.0) == 2
    ticks = [m.payload for m in LogReader(rec.stem_path) if m.topic == topics.TICK]
    assert [(t["tick"], t["t_s"], t["duration_ms"]) for t in ticks] == [
        (1, 12.5, 3.25),
        (2, 13.0, 1.0),
    ]


def test_finished_log_is_indexed_and_carries_json_and_foxglove_schemas(tmp_path: Path) -> None:
    shift = write_shift(tmp_path, ticks=10)
    with shift.recorder.segments[0].open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        assert summary.chunk_indexes
        schemas = {s.name: s.encoding for s in summary.schemas.values()}
        channels = {c.topic: c.message_encoding for c in summary.channels.values()}
        n = sum(1 for _ in reader.iter_messages())
    assert summary.statistics is not None
    assert n == summary.statistics.message_count
    assert schemas["foxglove.CompressedImage"] == "protobuf"
    assert schemas["foxglove.SceneUpdate"] == "protobuf"
    assert schemas["shelfmate.bt.Tick"] == "jsonschema"
    assert channels[topics.TICK] == "json"
    assert channels[topics.CAMERA_COLOR] == "protobuf"
    json_schema = json.loads(
        next(s for s in summary.schemas.values() if s.name == "shelfmate.bt.Tick").data
    )
    assert json_schema["required"] == ["tick", "t_s", "duration_ms", "status", "nodes"]


def test_a_message_reaches_the_file_within_250_ms_without_further_writes(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="s", flush_interval_s=0.1)) as rec:
        rec.write(
            topics.FAULTS, {"t_s": 0.0, "kind": "estop", "message": "", "state": "raised"}, 0.0
        )
        took = _wait_for(
            lambda: _readable_messages(rec.segments[0]) >= 1, 1.0, "the message in the file"
        )
    assert took <= 0.25


def test_rotation_by_size_gives_finished_segments_read_back_in_order(tmp_path: Path) -> None:
    shift = write_shift(tmp_path, ticks=80, chunk_size_bytes=4096, rotate_bytes=16 * 1024)
    segments = shift.recorder.segments
    assert len(segments) >= 3
    assert [files.parse_segment(p) for p in segments] == [
        ("shift", i + 1) for i in range(len(segments))
    ]
    assert all(files.is_finished(p) for p in segments)
    ticks = [m.payload["tick"] for m in LogReader(tmp_path / "shift") if m.topic == topics.TICK]
    assert ticks == list(range(1, 81))
    assert log_info(tmp_path).complete  # a directory holding one recording


def test_rotation_by_duration(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="s", rotate_s=0.15)) as rec:
        i = 0
        deadline = time.monotonic() + 5.0
        while len(rec.segments) < 3 and time.monotonic() < deadline:
            i += 1
            rec.write(topics.FAULTS, {"t_s": i, "kind": "k", "message": "", "state": "raised"}, i)
            time.sleep(0.01)
    assert len(rec.segments) >= 3
    seen = [m.payload["t_s"] for m in LogReader(rec.stem_path, topics=[topics.FAULTS])]
    assert [s for s in seen if isinstance(s, int)] == list(range(1, i + 1))


def _unfinished_copy(src: Path, dst: Path) -> None:
    data = src.read_bytes()
    dst.write_bytes(data[: len(data) * 2 // 3])


def test_a_new_recording_repairs_the_unfinished_segment_it_finds(tmp_path: Path) -> None:
    shift = write_shift(tmp_path / "a", ticks=40, chunk_size_bytes=4096)
    broken = tmp_path / "logs" / "old-0001.mcap"
    broken.parent.mkdir()
    _unfinished_copy(shift.recorder.segments[0], broken)
    assert not files.is_finished(broken)
    with Recorder(RecorderConfig(path=broken.parent)) as rec:
        assert [r.output for r in rec.repaired] == [broken]
        assert rec.repaired[0].truncated
        assert rec.repaired[0].kept > 0
        assert files.is_finished(broken)
        assert (broken.parent / "old-0001.mcap.unfinished").exists()
        assert rec.stem.startswith("shift-")


def test_a_segment_being_written_is_not_repaired_by_a_second_recorder(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="first")) as first:
        first.write(topics.FAULTS, {"t_s": 0, "kind": "k", "message": "", "state": "raised"}, 0)
        assert first.flush()
        with Recorder(RecorderConfig(path=tmp_path, stem="second")) as second:
            assert second.repaired == []
        assert not (tmp_path / "first-0001.mcap.unfinished").exists()
    assert log_info(first.stem_path).complete


def test_explicit_stem_refuses_to_overwrite_unless_asked(tmp_path: Path) -> None:
    Recorder(RecorderConfig(path=tmp_path / "demo.mcap")).close()
    with pytest.raises(FileExistsError, match="demo"):
        Recorder(RecorderConfig(path=tmp_path / "demo.mcap"))
    rec = Recorder(RecorderConfig(path=tmp_path / "demo.mcap", overwrite=True))
    rec.close()
    assert rec.segments == [tmp_path / "demo-0001.mcap"]


@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"flush_interval_s": 0.5}, "flush_interval_s"),
        ({"chunk_size_bytes": 10}, "chunk_size_bytes"),
        ({"rotate_bytes": 100}, "rotate_bytes"),
        ({"rotate_s": 0}, "rotate_s"),
        ({"compression": "gzip"}, "compression"),
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"stem": "a/b"}, "stem"),
    ],
)
def test_bad_config_names_the_field(
    tmp_path: Path, settings: dict[str, object], field: str
) -> None:
    with pytest.raises(LogbookConfigError, match=field):
        RecorderConfig(path=tmp_path, **settings)  # type: ignore[arg-type]


def test_unknown_topic_needs_a_schema_and_bad_payloads_are_refused(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="s", check_payloads=True)) as rec:
        with pytest.raises(PayloadError, match="/custom"):
            rec.write("/custom", {"x": 1}, 0.0)
        rec.write("/custom", {"x": 1}, 0.0, schema={"title": "my.Custom", "type": "object"})
        rec.write("/custom", {"x": 2}, 0.1)
        with pytest.raises(PayloadError, match="state"):
            rec.write(topics.FAULTS, {"t_s": 0, "kind": "k", "message": "", "state": "?"}, 0.0)
        with pytest.raises(PayloadError, match="t_s"):
            rec.write("/custom", {"x": 1}, -1.0)
        with pytest.raises(PayloadError, match="write_image"):
            rec.write(topics.CAMERA_COLOR, {}, 0.0)
        with pytest.raises(PayloadError, match="uint8"):
            rec.write_image(topics.CAMERA_COLOR, np.zeros((4, 4, 4), np.uint8), 0.0)
    assert [m.payload["x"] for m in LogReader(rec.stem_path, topics=["/custom"])] == [1, 2]
    with pytest.raises(RecorderClosedError):
        rec.write("/custom", {"x": 3}, 0.2)


def test_nan_and_numpy_values_are_written_as_strict_json(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:
        payload = {"a": float("nan"), "b": np.float32(1.5), "c": np.arange(3), "d": {1, 2}}
        rec.write("/odd", payload, 0.0, schema={"type": "object"})
    (msg,) = LogReader(rec.stem_path)
    assert msg.payload == {"a": None, "b": 1.5, "c": [0, 1, 2], "d": [1, 2]}


def test_images_and_scene_round_trip_as_foxglove_messages(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    color = np.zeros((40, 30, 3), np.uint8)
    color[:, :15] = (200, 30, 30)
    depth = rng.uniform(0.5, 2.0, (40, 30)).astype(np.float32)
    depth[0, 0] = np.nan
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:
        assert rec.write_image(topics.CAMERA_COLOR, color, 1.25)
        assert rec.write_image(topics.CAMERA_DEPTH, depth, 1.25)
        rec.write_scene(topics.SCENE, SCENE, 1.5)
    msgs = {m.topic: m for m in LogReader(rec.stem_path)}
    c = msgs[topics.CAMERA_COLOR].payload
    assert c["format"] == "jpeg"
    assert c["timestamp"] == {"seconds": 1, "nanos": 250_000_000}
    assert np.abs(decode_image(c).astype(int) - color.astype(int)).mean() < 6
    d = decode_image(msgs[topics.CAMERA_DEPTH].payload)
    assert np.isnan(d[0, 0])
    assert np.nanmax(np.abs(d - depth)) <= 0.0005 + 1e-6  # millimetre PNG
    update = msgs[topics.SCENE].payload
    assert update["deletions"][0]["type"] == 1  # ALL: boxes that left disappear
    boxes = {e["id"]: e for e in update["entities"] if e["id"].startswith("box-")}
    assert set(boxes) == {"box-1", "box-2", "box-3"}
    cube = boxes["box-2"]["cubes"][0]
    assert cube["size"] == pytest.approx({"x": 0.23, "y": 0.31, "z": 0.25})
    assert cube["pose"]["position"] == pytest.approx({"x": 0.65, "y": 0.155, "z": 0.125})
    assert cube["color"]["b"] > cube["color"]["r"]  # blue
    assert boxes["box-2"]["frame_id"] == "shelf"


def test_writes_from_many_threads_all_arrive(tmp_path: Path) -> None:
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:

        def worker(k: int) -> None:
            for i in range(200):
                rec.write(f"/t{k}", {"i": i}, i * 0.01, schema={"type": "object"})

        threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    info = log_info(rec.stem_path)
    assert info.message_counts == {f"/t{k}": 200 for k in range(4)}
    for k in range(4):
        seq = [m.payload["i"] for m in LogReader(rec.stem_path, topics=[f"/t{k}"])]
        assert seq == list(range(200))


def test_truncated_copies_never_yield_a_partial_message(tmp_path: Path) -> None:
    shift = write_shift(tmp_path / "a", ticks=30, chunk_size_bytes=2048)
    data = shift.recorder.segments[0].read_bytes()
    full = [m.payload for m in LogReader(shift.recorder.segments[0])]
    cut = tmp_path / "cut.mcap"
    previous = 0
    for size in np.linspace(0, len(data) - 1, 40).astype(int):
        cut.write_bytes(data[:size])
        reader = LogReader(cut)
        got = [m.payload for m in reader]
        assert got == full[: len(got)]  # a prefix, message for message
        assert reader.info.truncated
        assert len(got) >= previous
        previous = len(got)
    shutil.rmtree(tmp_path / "a")


def test_a_failing_writer_makes_writes_raise_with_the_cause(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def disk_full(*args: object, **kwargs: object) -> None:
        raise OSError(28, "No space left on device")

    rec = Recorder(RecorderConfig(path=tmp_path, stem="s"))
    monkeypatch.setattr(Writer, "add_message", disk_full)
    rec.write("/x", {"i": 0}, 0.0, schema={"type": "object"})
    with pytest.raises(RecorderFailedError, match="No space left") as e:
        rec.flush()
    assert isinstance(e.value, OSError)
    with pytest.raises(RecorderFailedError):
        rec.write("/x", {"i": 1}, 0.1)
    with pytest.raises(RecorderFailedError):
        rec.close()
    monkeypatch.undo()
    assert log_info(rec.stem_path).complete  # the segment was still finished


def test_detach_removes_the_handlers_and_the_activity_stream_it_enabled(tmp_path: Path) -> None:
    tree = small_tree()
    with Recorder(RecorderConfig(path=tmp_path, stem="s")) as rec:
        tr = TickRecorder(rec)
        tr.attach(tree)
        tree.tick()
        tr.detach(tree)
        tree.tick()
        assert tr.ticks == 1
    assert py_trees.blackboard.Blackboard.activity_stream is None
