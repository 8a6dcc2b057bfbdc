"""`shelfmate hw emulate`, `hw check --arm` and the station's real backend, as a user runs them."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from core.calibration import Calibration, as_rows
from core.camera import CameraPose
from station.kiosk.config import config_from_mapping


def _cli(*args: str, timeout_s: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "station.cli", *args],
        capture_output=True,
        text=True,
        check=False,
        timeout=timeout_s,
    )


def _design_calibration(tmp_path: Path) -> Path:
    path = tmp_path / "calibration.json"
    Calibration(T_shelf_cam=as_rows(CameraPose().T_shelf_cam())).save(path)
    return path


@pytest.fixture
def emulator(tmp_path: Path) -> Iterator[tuple[int, Path]]:
    events = tmp_path / "events.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "station.cli", "hw", "emulate", "--port", "0",
         "--events", str(events)],
        stdout=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        assert "shelfmate_server.drl on 127.0.0.1:" in line, line
        port = int(line.split("127.0.0.1:")[1].split()[0])
        yield port, events
    finally:
        proc.terminate()
        proc.wait(10)
        if proc.stdout is not None:
            proc.stdout.close()


def test_hw_check_reports_the_emulated_controller(emulator: tuple[int, Path]) -> None:
    port, events = emulator
    r = _cli("hw", "check", "--arm", f"127.0.0.1:{port}", "--json")
    assert r.returncode == 0, r.stderr
    arm = json.loads(r.stdout)["arm"]
    assert arm["version"] == "shelfmate-drl 1"
    assert arm["robot_state"] == "STANDBY"
    assert arm["ready_to_arm"] is True
    assert arm["rtt_ms"]["n"] > 5
    assert arm["tcp_m"] == pytest.approx([1.15, -0.40, 0.45], abs=0.01)
    kinds = [json.loads(x)["kind"] for x in events.read_text().splitlines()]
    assert kinds[:2] == ["listening", "session_start"]


def test_hw_check_refuses_a_controller_set_up_otherwise(
    emulator: tuple[int, Path], tmp_path: Path
) -> None:
    port, _ = emulator
    r = _cli("hw", "check", "--arm", f"127.0.0.1:{port}")
    assert "ready to arm" in r.stdout
    cal = _design_calibration(tmp_path)
    station = tmp_path / "station.toml"
    station.write_text(
        f'calibration = "{cal}"\n[arm]\naddress = "127.0.0.1:{port}"\ntcp_offset_mm = [0, 0, 95]\n'
    )
    r = _cli("hw", "check", "--config", str(station), "--json")
    arm = json.loads(r.stdout)["arm"]
    assert arm["ready_to_arm"] is False
    assert "TCP offset" in arm["why"]


def test_hw_check_with_nothing_listening_says_what_to_check() -> None:
    r = _cli("hw", "check", "--arm", "127.0.0.1:9", "--json")
    arm = json.loads(r.stdout)["arm"]
    assert arm["ready_to_arm"] is False
    assert "is shelfmate_server running" in arm["why"]


def test_the_real_backend_needs_an_arm_a_camera_a_calibration_and_hashed_passwords(
    tmp_path: Path,
) -> None:
    with pytest.raises(ValueError, match=r"arm\.address"):
        config_from_mapping({"backend": "real"})
    with pytest.raises(ValueError, match=r"camera\.serial"):
        config_from_mapping({"backend": "real", "arm": {"address": "10.0.0.2:20002"}})
    base = {"backend": "real", "arm": {"address": "10.0.0.2:20002"}, "camera": {"serial": "1"}}
    with pytest.raises(ValueError, match="calibration"):
        config_from_mapping(base)
    cal = _design_calibration(tmp_path)
    with pytest.raises(ValueError, match="plain passwords"):
        config_from_mapping({**base, "calibration": str(cal)})
    with pytest.raises(ValueError, match="host:port"):
        config_from_mapping({"arm": {"address": "10.0.0.2"}})


def test_bench_hw_measures_the_link_on_a_few_trials() -> None:
    t0 = time.monotonic()
    r = _cli("bench", "hw", "--stops", "20", "--kills", "1", "--silences", "1", "--json",
             timeout_s=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["stop"]["matched"] == 20
    assert data["watchdog"]["link_frozen"]["later_than_bound"] == 0
    assert data["watchdog"]["station_killed"]["later_than_bound"] == 0
    assert data["comms_lost"]["moved_before_rearm"] == 0
    assert time.monotonic() - t0 < 120


def test_a_station_on_the_real_backend_stops_the_emulated_controller() -> None:
    from station.kiosk.bench import bench_stop

    r = bench_stop(3, llm=False, tts=False, arm="doosan")
    assert r["arm"] == "doosan"
    assert r["controller_stop_ms"]["measured"] == 3
    assert r["arm_moving_after"] is False


def _hold_the_gil(seconds: float) -> None:
    """Keep the GIL for ``seconds``: the station's process stalled, as a model load or a
    big render stalls it. A switch interval longer than the stall means no other thread
    of this process asks for the GIL before the loop ends, however loaded the machine."""
    before = sys.getswitchinterval()
    sys.setswitchinterval(10 * seconds)
    try:
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            pass
    finally:
        sys.setswitchinterval(before)


def test_a_stalled_station_process_is_not_taken_for_a_stuck_link_process(
    emulator: tuple[int, Path],
) -> None:
    # The controller in its own process (hw emulate): only the station's process stalls.
    from hal.clock import RealClock
    from hal.doosan.arm import DoosanArm, DoosanArmConfig
    from hal.doosan.link_process import ProcessLink

    arm = DoosanArm(DoosanArmConfig(host="127.0.0.1", port=emulator[0]), RealClock())
    arm.configure()
    try:
        link = arm.link
        assert isinstance(link, ProcessLink)
        link.latest()
        t0 = time.perf_counter()
        _hold_the_gil(0.7)  # > 2 x the 250 ms silence timeout, < the 1 s host timeout
        assert time.perf_counter() - t0 > 0.5
        st = link.latest()  # the reader catches up on the states waiting in the pipe
        assert time.monotonic() - st.received_s < 0.25
        assert link.lost is None
    finally:
        arm.shutdown()
