"""The RealSense driver on recordings of the simulated camera, played through the real
pyrealsense2 pipeline (no camera attached: the recordings stand in for one)."""

from __future__ import annotations

import itertools
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from core.camera import Intrinsics
from core.frames import Frame
from hal.clock import RealClock
from hal.errors import ConfigError, DeviceError, NoFrameError
from hal.factory import RigConfig, create_rig
from hal.faults import FaultConfig
from hal.lifecycle import Device
from hal.realsense.camera import RealSenseCamera, RealSenseCameraConfig
from hal.realsense.record import calibration_path, record_frames
from hal.realsense.rotation import rotate_image, rotate_intrinsics
from sim.generator import generate_scene
from tests.hal.contract import CameraContract

pytest.importorskip("pyrealsense2")


def _sim_frames(n: int, seed: int = 1) -> list[Frame]:
    frames = []
    with create_rig(RigConfig(), scene=generate_scene(seed, 6)) as rig:
        for _ in range(n):
            frames.append(rig.camera.read())
            rig.clock.advance(0.2)  # type: ignore[attr-defined]
    return frames


@pytest.fixture(scope="module")
def sim_frames() -> list[Frame]:
    return _sim_frames(3)


@pytest.fixture(scope="module")
def recording(sim_frames: list[Frame], tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rs") / "shelf.db3"
    record_frames(path, sim_frames)
    return path


def _camera(path: Path, calibrated_by: Path | None = None, **settings: Any) -> RealSenseCamera:
    calibration = calibration_path(calibrated_by or path)
    settings = {"frame_timeout_s": 5.0, **settings}  # a loaded machine is slow per frame
    config = RealSenseCameraConfig(file=str(path), calibration=str(calibration), **settings)
    return RealSenseCamera(config, RealClock())


def test_played_back_frames_are_the_simulated_ones(
    recording: Path, sim_frames: list[Frame]
) -> None:
    with _camera(recording) as cam:
        got = [cam.read() for _ in sim_frames]
        with pytest.raises(NoFrameError, match="recording is over"):
            cam.read()
    for frame, truth in zip(got, sim_frames, strict=True):
        assert frame.intrinsics == truth.intrinsics  # turned back upright
        assert np.array_equal(frame.color, truth.color)
        np.testing.assert_allclose(frame.T_shelf_cam, truth.T_shelf_cam)
        both = ~np.isnan(frame.depth_m) & ~np.isnan(truth.depth_m)
        # Aligning depth to colour leaves a few holes at steep surfaces (the floor);
        # elsewhere depth is the simulator's to the z16 step (1 mm).
        assert both.mean() > 0.97
        err = np.abs(frame.depth_m[both] - truth.depth_m[both])
        assert np.mean(err <= 0.0006) > 0.98
    assert [f.seq for f in got] == [1, 2, 3]
    assert [f.device_t_ms for f in got] == pytest.approx([1000 / 30, 2000 / 30, 3000 / 30])
    assert all(b.t_s > a.t_s for a, b in itertools.pairwise(got))


class _SlowStart:
    """pyrealsense2 with a pipeline whose ``start`` returns late, as on a loaded
    machine: the recording is already playing while the driver sets it up."""

    def __init__(self, rs: Any, delay_s: float) -> None:
        self._rs, self._delay_s = rs, delay_s

    def __getattr__(self, name: str) -> Any:
        return getattr(self._rs, name)

    def pipeline(self) -> Any:
        rs, delay_s = self._rs, self._delay_s

        class Pipeline(rs.pipeline):  # type: ignore[misc,name-defined]
            def start(self, *args: Any) -> Any:
                profile = super().start(*args)
                time.sleep(delay_s)  # a stall, not a wait for an event
                return profile

        return Pipeline()


def test_a_slow_start_loses_none_of_the_recording(
    recording: Path, sim_frames: list[Frame], monkeypatch: pytest.MonkeyPatch
) -> None:
    import hal.realsense.camera as driver

    rs = driver.import_rs()
    monkeypatch.setattr(driver, "import_rs", lambda: _SlowStart(rs, 0.2))
    with _camera(recording) as cam:
        got = [cam.read().device_t_ms for _ in sim_frames]
    assert got == pytest.approx([1000 / 30, 2000 / 30, 3000 / 30])


def test_gaps_in_the_device_frame_numbers_count_as_dropped(
    sim_frames: list[Frame], tmp_path: Path
) -> None:
    path = tmp_path / "gaps.db3"
    record_frames(path, sim_frames, frame_numbers=[1, 2, 5])
    with _camera(path) as cam:
        seqs = [cam.read().seq for _ in sim_frames]
        assert cam.dropped_frames == 2
    assert seqs == [1, 2, 3]  # our numbering has no gaps


@pytest.mark.parametrize(
    ("content", "settings", "message"),
    [
        (None, {}, "no recording at"),
        (b"\x00not a recording" * 1000, {}, "cannot start the recording"),
        ("cut", {}, "cannot start the recording"),
        ("ok", {"width": 1280, "height": 720}, "in this mode"),
        ("ok", {"fps": 15}, "in this mode"),
    ],
    ids=["missing", "corrupt", "cut-short", "wrong-size", "wrong-rate"],
)
def test_a_bad_recording_is_one_clear_error_in_well_under_its_timeout(
    recording: Path, tmp_path: Path, content: Any, settings: dict[str, Any], message: str
) -> None:
    path = tmp_path / "bad.db3"
    if content == "ok":
        path = recording
    elif content == "cut":
        data = recording.read_bytes()
        path.write_bytes(data[: len(data) // 2])
    elif content is not None:
        path.write_bytes(content)
    cam = _camera(path, recording, **settings)
    t0 = time.monotonic()
    with pytest.raises(DeviceError, match=message) as info:
        cam.configure()
    assert time.monotonic() - t0 < cam.config.frame_timeout_s
    assert "\n" not in str(info.value)
    cam.shutdown()


def test_no_calibration_is_refused_at_configure(recording: Path) -> None:
    cam = RealSenseCamera(RealSenseCameraConfig(file=str(recording)), RealClock())
    with pytest.raises(ConfigError, match="no calibration"):
        cam.configure()


@pytest.mark.parametrize("turns", [1, 2, 3])
def test_turned_intrinsics_project_where_the_turned_image_puts_a_point(turns: int) -> None:
    k = Intrinsics(
        width=640,
        height=480,
        fx=380.0,
        fy=385.0,
        cx=322.3,
        cy=241.7,
        model="brown_conrady",
        coeffs=(0.05, -0.02, 0.001, -0.002, 0.003),
    )
    turned = rotate_intrinsics(k, turns)
    image = np.zeros((k.height, k.width), dtype=np.uint8)
    rng = np.random.default_rng(turns)
    for p in rng.uniform([-0.4, -0.3, 1.0], [0.4, 0.3, 2.0], size=(20, 3)):
        u, v = (round(c) for c in k.project(p))
        if not (0 <= u < k.width and 0 <= v < k.height):
            continue
        image[:] = 0
        image[v, u] = 1
        vt, ut = np.argwhere(rotate_image(image, turns))[0]
        # The same ray in the turned camera: its optical frame turned about z.
        x, y, z = p
        for _ in range(turns):
            x, y = -y, x
        uu, vv = turned.project((x, y, z))
        assert abs(uu - ut) < 0.5 + abs(k.project(p)[0] - u) + 1e-6
        assert abs(vv - vt) < 0.5 + abs(k.project(p)[1] - v) + 1e-6


class TestRealSenseContract(CameraContract):
    """The camera contract on the driver, over recordings of the simulated camera."""

    @pytest.fixture(autouse=True)
    def _recordings(self, recording: Path, tmp_path_factory: pytest.TempPathFactory) -> None:
        self.recording = recording
        one = tmp_path_factory.getbasetemp() / "one-frame.db3"
        if not one.exists():
            record_frames(one, _sim_frames(1))
        self.one_frame = one

    def make(self, fault: str | None = None) -> Device:
        faults = {
            "configure_fails_once": FaultConfig(fail_on={"configure": 1}),
            "activate_fails_once": FaultConfig(fail_on={"activate": 1}),
            "read_times_out_once": FaultConfig(timeout_on={"read": 1}),
            "comms_lost_after_2_calls": FaultConfig(comms_lost_after_calls=2),
        }
        if fault == "stream_freezes_after_1_frame":
            return _camera(self.one_frame)  # a camera that sent one frame, then nothing
        return _camera(self.recording, faults=faults.get(fault or "", FaultConfig()))

    def advance(self, seconds: float) -> None:
        time.sleep(seconds)


class _Cable:
    """The USB cable of a camera made from a looping recording: pull it, plug it back."""

    def __init__(self) -> None:
        self.plugged = True
        self.back_when_restarted = False
        self.resets = 0


class _CablePipe:
    """The driver's pipeline, seen through the cable: nothing comes while it is out."""

    def __init__(self, pipe: Any, cable: _Cable) -> None:
        self.pipe, self.cable = pipe, cable

    def try_wait_for_frames(self, timeout_ms: int) -> tuple[bool, Any]:
        if not self.cable.plugged:
            time.sleep(timeout_ms / 1e3)
            return False, None
        ok, frames = self.pipe.try_wait_for_frames(timeout_ms)
        return bool(ok), frames

    def stop(self) -> None:
        self.pipe.stop()


class _UnpluggableCamera(RealSenseCamera):
    """The driver's camera path (restarts, hardware reset) on a looping recording whose
    cable a test pulls; everything else is the production code."""

    def __init__(self, recording: Path, cable: _Cable) -> None:
        config = RealSenseCameraConfig(
            file=str(recording),
            calibration=str(calibration_path(recording)),
            real_time=True,
            loop=True,
            frame_timeout_s=0.3,
            reconnect_tries=2,
        )
        super().__init__(config, RealClock())
        self.cable = cable

    def _capture(self) -> None:
        self._stream()  # as a camera, not as a recording

    def _open(self) -> None:
        if not self.cable.plugged:
            if not self.cable.back_when_restarted:
                raise DeviceError("camera: no device connected")
            self.cable.plugged = True
        super()._open()
        self._pipe = _CablePipe(self._pipe, self.cable)
        self._device = self  # its hardware reset goes to the cable

    def hardware_reset(self) -> None:
        self.cable.resets += 1


def test_a_camera_that_comes_back_is_restarted_and_streams_again(recording: Path) -> None:
    cable = _Cable()
    with _UnpluggableCamera(recording, cable) as cam:
        before = cam.read().seq
        cable.plugged, cable.back_when_restarted = False, True
        deadline = time.monotonic() + 10
        while cam.reconnects < 1:
            assert time.monotonic() < deadline, "no restart"
            time.sleep(0.05)
        after = cam.read()  # a frame from after the restart
        assert after.seq > before
        assert cam.reconnects == 1
        assert cable.resets == 0  # the first restart needs no reset


def test_a_camera_gone_for_good_is_reset_once_then_comms_lost(recording: Path) -> None:
    from hal.errors import CommsLost

    cable = _Cable()
    with _UnpluggableCamera(recording, cable) as cam:
        cam.read()
        cable.plugged = False
        deadline = time.monotonic() + 15
        while cam.reconnects < 2 or cam._error is None:
            assert time.monotonic() < deadline, "the driver did not give up"
            time.sleep(0.05)
        with pytest.raises(CommsLost, match="cleanup"):
            cam.read_latest(max_age_s=30.0)
        assert cable.resets == 1  # before the last try
        assert cam.reconnects == 2


def test_the_driver_loads_no_physics_engine_and_the_cli_no_realsense_sdk() -> None:
    import subprocess
    import sys

    code = (
        "import sys, hal.realsense.camera, hal.realsense.record\n"
        "print(','.join(m for m in ('pybullet', 'torch') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == ""  # a camera driver on the kiosk machine needs neither
    code = "import sys, station.cli\nprint('pyrealsense2' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False)
    assert r.stdout.strip() == "False"  # imported by the driver when it is used


@pytest.mark.parametrize("model", ["brown_conrady", "inverse_brown_conrady"])
def test_the_lens_distortion_goes_through_the_stream_profile(
    model: str, sim_frames: list[Frame], tmp_path: Path
) -> None:
    from dataclasses import replace

    lens = replace(
        sim_frames[0].intrinsics, model=model, coeffs=(0.04, -0.01, 0.0012, -0.0008, 0.002)
    )
    path = tmp_path / f"{model}.db3"
    # Three frames, not one: a one-frame recording's playback can report "stopped"
    # before the pipeline hands its frame over on a loaded machine (seen in make test).
    record_frames(path, [replace(f, intrinsics=lens) for f in sim_frames])
    with _camera(path) as cam:
        got = cam.read().intrinsics
    assert got.model == model
    assert got.coeffs == pytest.approx(lens.coeffs, abs=1e-6)  # turned there and back
    assert (got.fx, got.fy, got.cx, got.cy) == pytest.approx((lens.fx, lens.fy, lens.cx, lens.cy))
