"""The Doosan controller from the station's side: emulate it, check it, benchmark the link.

- :func:`serve_emulator`: the shipped DRL program on an emulated controller on
  127.0.0.1 until SIGINT / SIGTERM (``shelfmate hw emulate``); its stop() calls and
  sessions go to an events file (JSON lines) for benchmarks.
- :func:`check_controller`: connect as the driver does and report what the
  controller says (``shelfmate hw check --arm``); it never arms.
- :func:`bench_hw`: the stop path, the controller's watchdog and the client's
  link-loss detection, measured against an emulator in its own process
  (``shelfmate bench hw``).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from tqdm import tqdm

from hal.clock import RealClock
from hal.doosan.arm import DoosanArm, DoosanArmConfig
from hal.doosan.emulator.controller import EmulatedController
from hal.errors import CommsLost, ConfigError, HalError


def serve_emulator(
    *, port: int, watchdog_ms: int, events: Path | None, on_ready: Callable[[int], None]
) -> None:
    """Run the emulated controller until SIGINT or SIGTERM."""
    sink = events.open("a", buffering=1) if events is not None else None
    lock = threading.Lock()

    def emit(event: dict[str, Any]) -> None:
        if sink is not None:
            with lock:
                sink.write(json.dumps(event) + "\n")

    done = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.set())
    ctl = EmulatedController(settings={"PORT": port, "WATCHDOG_MS": watchdog_ms}, on_event=emit)
    try:
        ctl.start()
        emit({"kind": "listening", "port": ctl.port, "pid": os.getpid()})
        on_ready(ctl.port)
        while not done.wait(0.2):
            if ctl.error is not None:
                raise RuntimeError(f"the DRL program stopped: {ctl.error!r}")
    finally:
        ctl.halt()
        if sink is not None:
            sink.close()


def check_controller(config: DoosanArmConfig) -> dict[str, Any]:
    """Connect (configure, not activate) and report the controller's state and the link."""
    arm = DoosanArm(config, RealClock())
    report: dict[str, Any] = {"address": f"{config.host}:{config.port}"}
    try:
        arm.configure()
    except ConfigError as e:
        return {**report, "ready_to_arm": False, "why": str(e)}
    except HalError as e:
        return {**report, "ready_to_arm": False, "why": str(e), "reachable": False}
    try:
        link = arm.connected_link()
        time.sleep(0.5)  # half a second of heartbeats: round trips
        st = link.latest()
        hello = link.hello
        assert hello is not None
        tcp = arm.state().tcp
        rtts = sorted(link.rtts_s)
        stopped = st.robot_state not in (1, 2) or st.fault != 0
        report |= {
            "reachable": True,
            "version": hello.version,
            "watchdog_ms": hello.watchdog_ms,
            "max_tcp_mm_s": hello.max_tcp_mm_s,
            "robot_state": st.state_name,
            "tcp_m": [round(v, 4) for v in tcp.position_m],
            "tcp_quat_xyzw": [round(v, 4) for v in tcp.quat_xyzw],
            "posj_deg": [round(v, 2) for v in st.posj_deg],
            "valve_do": {"index": hello.valve_do, "on": st.output_on(hello.valve_do)},
            "vacuum_di": {"index": hello.vacuum_di, "on": st.input_on(hello.vacuum_di)},
            "rtt_ms": _stats_ms(rtts),
            "ready_to_arm": not stopped,
        }
        if stopped:
            report["why"] = f"the robot is in {st.state_name} (fault {st.fault}): reset it first"
        return report
    finally:
        arm.shutdown()


def _stats_ms(values_s: list[float]) -> dict[str, float]:
    if not values_s:
        return {"n": 0}
    v = sorted(values_s)
    return {
        "n": len(v),
        "median": round(statistics.median(v) * 1000, 3),
        "p99": round(v[min(len(v) - 1, int(0.99 * len(v)))] * 1000, 3),
        "max": round(v[-1] * 1000, 3),
    }


# --- the benchmark ---------------------------------------------------------------------
class Emulator:
    """``shelfmate hw emulate`` in its own process, and its events."""

    def __init__(self, watchdog_ms: int) -> None:
        self.dir = tempfile.TemporaryDirectory(prefix="shelfmate-hw-")
        self.events_path = Path(self.dir.name) / "events.jsonl"
        cmd = [
            sys.executable, "-m", "station.cli", "hw", "emulate", "--port", "0",
            "--watchdog-ms", str(watchdog_ms), "--events", str(self.events_path),
        ]  # fmt: skip
        self.proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
        self.port = int(self.wait_for(lambda e: e["kind"] == "listening", 60.0)["port"])

    def events(self) -> list[dict[str, Any]]:
        if not self.events_path.exists():
            return []
        lines = self.events_path.read_text().splitlines()
        return [json.loads(line) for line in lines if line.endswith("}")]

    def wait_for(
        self, pred: Callable[[dict[str, Any]], bool], timeout_s: float, *, start: int = 0
    ) -> dict[str, Any]:
        """The first event from index ``start`` on that satisfies ``pred``."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for e in self.events()[start:]:
                if pred(e):
                    return e
            if self.proc.poll() is not None:
                raise RuntimeError(f"the emulator exited ({self.proc.returncode})")
            time.sleep(0.01)
        raise TimeoutError("the emulator did not report in time")

    def close(self) -> None:
        self.proc.send_signal(signal.SIGCONT)
        self.proc.terminate()
        try:
            self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.dir.cleanup()


_CLIENT = """
import sys, time
from hal.clock import RealClock
from hal.doosan.arm import DoosanArm, DoosanArmConfig
arm = DoosanArm(DoosanArmConfig(host="127.0.0.1", port=int(sys.argv[1])), RealClock())
arm.configure(); arm.activate()
q = arm.state().q_rad
arm.move_joint((q[0] + float(sys.argv[2]), *q[1:]), speed_frac=0.3)
print("moving", arm.link._proc.pid, flush=True)  # the link process's pid
time.sleep(60)
"""

#: How the client goes away, and the bound its stop must meet after the last message.
GONE = {
    "station_killed": ("SIGKILL the station's process", 0.25),
    "link_frozen": ("SIGSTOP the link process (the controller's watchdog acts)", 0.25),
    "station_frozen": ("SIGSTOP the station's process (the link's host timeout acts)", 1.25),
}


def bench_hw(*, stops: int, kills: int, silences: int, watchdog_ms: int = 200) -> dict[str, Any]:
    """Measure the three link targets against an emulator in its own process."""
    emu = Emulator(watchdog_ms)
    try:
        stop_path = _bench_stops(emu, stops)
        watchdog = {how: _bench_client_gone(emu, kills, how) for how in GONE}
        lost = _bench_silence(emu, silences)
    finally:
        emu.close()
    return {"stop": stop_path, "watchdog": watchdog, "comms_lost": lost}


@contextlib.contextmanager
def _arm(port: int) -> Iterator[DoosanArm]:
    arm = DoosanArm(DoosanArmConfig(host="127.0.0.1", port=port), RealClock())
    arm.configure()
    arm.activate()
    try:
        yield arm
    finally:
        arm.shutdown()


def _bench_stops(emu: Emulator, n: int) -> dict[str, Any]:
    """stop() on the PC -> the program's stop() call, half of them mid-motion."""
    sent_ns: list[int] = []
    with _arm(emu.port) as arm:
        q0 = arm.state().q_rad
        for i in tqdm(range(n), desc="stops", leave=False, disable=None):
            if i % 2 == 0:
                sign = 1 if (i // 2) % 2 == 0 else -1
                arm.move_joint((q0[0] + sign * 0.2, *q0[1:]), speed_frac=0.3)
                time.sleep(0.02)  # mid-motion, with the state streaming at 50 Hz
            t = time.monotonic_ns()
            arm.stop()
            sent_ns.append(t)
            time.sleep(0.01)
        emu.wait_for(lambda e: e["kind"] == "stop" and e["t_ns"] > sent_ns[-1], 5.0, start=0)
    stop_ns = sorted(e["t_ns"] for e in emu.events() if e["kind"] == "stop")
    lat = []
    for t in sent_ns:
        after = next((s for s in stop_ns if s >= t), None)
        if after is not None:
            lat.append((after - t) / 1e9)
    return {"stops": n, "matched": len(lat), "latency_ms": _stats_ms(lat), "target_p99_ms": 20}


def _bench_client_gone(emu: Emulator, n: int, how: str) -> dict[str, Any]:
    """A client killed or frozen mid-motion (``how``: a key of :data:`GONE`); how long
    after its last message the controller's program stopped the arm."""
    what, bound_s = GONE[how]
    gaps, late = [], 0
    after_signal: list[float] = []
    for i in tqdm(range(n), desc=how, leave=False, disable=None):
        sign = 1 if i % 2 == 0 else -1
        proc = subprocess.Popen(
            [sys.executable, "-c", _CLIENT, str(emu.port), str(sign * 0.5)],
            stdout=subprocess.PIPE,
            text=True,
        )
        link_pid = 0
        try:
            assert proc.stdout is not None
            words = proc.stdout.readline().split()
            if not words or words[0] != "moving":
                raise RuntimeError("the client process did not start its move")
            link_pid = int(words[1])
            time.sleep(0.05)
            before = len(emu.events())
            t_signal = time.monotonic_ns()
            if how == "station_killed":
                proc.send_signal(signal.SIGKILL)
            elif how == "link_frozen":
                os.kill(link_pid, signal.SIGSTOP)
            else:
                proc.send_signal(signal.SIGSTOP)
            end = emu.wait_for(lambda e: e["kind"] == "session_end", 5.0, start=before)
            last_rx = end["last_rx_ns"]
            events = emu.events()[before:]
            stops = [e["t_ns"] for e in events if e["kind"] == "stop" and e["t_ns"] >= last_rx]
            gap_s = (min(stops) - last_rx) / 1e9 if stops else float("inf")
            gaps.append(gap_s)
            if stops:
                after_signal.append((min(stops) - t_signal) / 1e9)
            late += gap_s > bound_s
        finally:
            with contextlib.suppress(ProcessLookupError):
                if link_pid:
                    os.kill(link_pid, signal.SIGKILL)
            proc.kill()
            proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
    finite = [g for g in gaps if g != float("inf")]
    return {
        "how": what,
        "clients": n,
        "stop_after_last_message_ms": _stats_ms(finite),
        "stop_after_signal_ms": _stats_ms(after_signal),
        "bound_ms": round(bound_s * 1000),
        "later_than_bound": late,
    }


def _bench_silence(emu: Emulator, n: int) -> dict[str, Any]:
    """The emulator process frozen (SIGSTOP): how long until the client says CommsLost,
    and that nothing moves again before a reconfigure and re-arm."""
    delays, moved_before_rearm = [], 0
    for _ in tqdm(range(n), desc="silences", leave=False, disable=None):
        before = len(emu.events())
        with _arm(emu.port) as arm:
            link = arm.connected_link()
            time.sleep(0.05)
            t0 = time.monotonic()
            emu.proc.send_signal(signal.SIGSTOP)
            while link.lost is None and time.monotonic() - t0 < 2.0:
                time.sleep(0.001)
            delays.append(time.monotonic() - t0)
            emu.proc.send_signal(signal.SIGCONT)
            try:
                q = arm.state().q_rad
                arm.move_joint((q[0] + 0.1, *q[1:]))
                moved_before_rearm += 1
            except CommsLost:
                pass
            arm.deactivate()
        emu.wait_for(lambda e: e["kind"] == "session_end", 5.0, start=before)
    within = sum(d <= 0.25 for d in delays)
    return {
        "silences": n,
        "detected_ms": _stats_ms(delays),
        "within_client_timeout": f"{within}/{n}",
        "moved_before_rearm": moved_before_rearm,
    }
