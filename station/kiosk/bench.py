"""``shelfmate bench stop``: STOP latency from the HTTP request to the HAL's ``arm.stop()``.

The kiosk runs for real (uvicorn on a free port, the live cell in real time, a
clearing task under way); the arm's ``stop`` is wrapped to timestamp its call.
Meanwhile the load threads keep the LLM (llama.cpp parses) and speech busy
(pyttsx3 syntheses in a loop, the kiosk's own TTS thread, and the kiosk's own
speech-to-text decoding a WAV in a loop in the server process). Each press is timed from just
before the client sends ``POST /api/stop`` to the moment ``arm.stop()`` is entered;
with ``--arm doosan`` (the real backend against ``hw emulate`` in its own process: no
physics in the kiosk's process) also to the emulated controller's own ``stop()``.
"""

from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import httpx
import numpy as np

from hal.errors import HalError
from interaction.errors import InteractionError
from station.kiosk.config import StationConfig, TtsConfig
from station.kiosk.server import KioskServer
from station.kiosk.speech import KioskSpeech

TARGET_P99_MS = 100.0
#: STOP press -> the (emulated) Doosan controller's stop() call.
DOOSAN_TARGET_P99_MS = 30.0
SENTENCE = (
    "Please take boxes three, four, one and two when I ask; box four holds up box three, "
    "so it comes off first. Is that OK?"
)


class _Load:
    """Background work: LLM parses and TTS syntheses in a loop until stopped."""

    def __init__(
        self, *, llm: bool, tts: bool, seed: int, boxes: int, speech: KioskSpeech | None
    ) -> None:
        self.stop = threading.Event()
        self.llm_calls: list[float] = []
        self.tts_calls: list[float] = []
        self.stt_calls: list[float] = []
        self.errors: list[str] = []
        self.threads = []
        self.speech = speech
        if llm:
            self.threads.append(threading.Thread(target=self._llm, args=(seed, boxes), daemon=True))
        if tts:
            self.threads.append(threading.Thread(target=self._tts, daemon=True))
            self.threads.append(threading.Thread(target=self._stt, daemon=True))

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=60)

    def _llm(self, seed: int, boxes: int) -> None:
        from interaction.llm import LlmConfig, LlmParser
        from sim.generator import generate_scene

        try:
            scene = generate_scene(seed, boxes)
            parser = LlmParser(LlmConfig())
            parser.load()
            while not self.stop.is_set():
                t0 = time.perf_counter()
                parser.parse("the box under the blue one please", scene, timeout_s=30)
                self.llm_calls.append(time.perf_counter() - t0)
        except (InteractionError, OSError, RuntimeError) as e:
            self.errors.append(f"llm: {e}")

    def _tts(self) -> None:
        from interaction.speech.tts import TtsWorker

        with TemporaryDirectory(prefix="shelfmate-bench-tts-") as d, TtsWorker() as w:
            while not self.stop.is_set():
                t0 = time.perf_counter()
                try:
                    w.synthesize(SENTENCE, Path(d) / "load.wav")
                except (InteractionError, OSError) as e:
                    self.errors.append(f"tts: {e}")
                    continue
                self.tts_calls.append(time.perf_counter() - t0)

    def _stt(self) -> None:
        """The kiosk's own speech-to-text (in the server process) decoding in a loop."""
        from interaction.speech.tts import synthesize

        assert self.speech is not None
        with TemporaryDirectory(prefix="shelfmate-bench-stt-") as d:
            try:
                wav = synthesize("take box three please", Path(d) / "stt.wav").read_bytes()
            except (InteractionError, OSError) as e:
                self.errors.append(f"stt: {e}")
                return
        while not self.stop.is_set():
            t0 = time.perf_counter()
            try:
                self.speech.transcribe(wav, None)
            except (InteractionError, ValueError) as e:
                self.errors.append(f"stt: {e}")
                return
            self.stt_calls.append(time.perf_counter() - t0)


def _pct(xs: list[float], q: float) -> float:
    return round(float(np.percentile(xs, q)), 2) if xs else 0.0


@contextlib.contextmanager
def _doosan_cell(config: StationConfig, work: Path) -> Iterator[tuple[StationConfig, Any]]:
    """The real backend: the Doosan driver against ``hw emulate`` in its own process, a
    recording of the simulated shelf for the camera, hashed passwords. Yields the config
    and the emulator (its events give the controller's stop() times)."""
    from station.camera_bench import record_sim
    from station.doosan_tools import Emulator
    from station.kiosk.config import ArmConfig, CameraConfig, UserConfig
    from station.kiosk.security import hash_password

    rec = record_sim(work / "shelf.db3", seed=config.seed, boxes=config.boxes, frames=3)
    users = tuple(
        UserConfig(name=u.name, role=u.role, password_hash=hash_password(u.password))
        for u in config.users
    )
    emu = Emulator(watchdog_ms=200)
    try:
        yield (
            replace(
                config,
                backend="real",
                arm=ArmConfig(address=f"127.0.0.1:{emu.port}"),
                camera=CameraConfig(recording=rec["recording"]),
                calibration=rec["calibration"],
                users=users,
            ),
            emu,
        )
    finally:
        emu.close()


def bench_stop(
    presses: int = 100,
    *,
    seed: int = 0,
    boxes: int = 6,
    llm: bool = True,
    tts: bool = True,
    progress: bool = False,
    arm: str = "sim",
) -> dict[str, Any]:
    """Press STOP ``presses`` times through HTTP while the LLM and speech are busy.

    ``arm="doosan"``: the station's real backend (Doosan driver, a recording for the
    camera) against an emulated controller in its own process; each press is then also
    timed to the controller's own stop() call.
    """
    config = StationConfig(seed=seed, boxes=boxes, log_dir="", tts=TtsConfig(enabled=tts))
    config = replace(config, bind=replace(config.bind, port=0))
    if arm not in ("sim", "doosan"):
        raise ValueError(f"arm must be sim or doosan, got {arm!r}")
    with contextlib.ExitStack() as stack:
        emu = None
        if arm == "doosan":
            work = Path(stack.enter_context(TemporaryDirectory(prefix="shelfmate-stop-")))
            config, emu = stack.enter_context(_doosan_cell(config, work))
        return _press(config, presses, llm=llm, tts=tts, progress=progress, emulator=emu)


def _press(
    config: StationConfig,
    presses: int,
    *,
    llm: bool,
    tts: bool,
    progress: bool,
    emulator: Any,
) -> dict[str, Any]:
    seed, boxes = config.seed, config.boxes
    rng = np.random.default_rng(seed)
    called: list[float] = []
    latencies: list[float] = []
    round_trips: list[float] = []
    pressed_ns: list[int] = []
    with KioskServer(config) as server:
        load = _Load(llm=llm, tts=tts, seed=seed, boxes=boxes, speech=server.speech)
        arm = server.station.cell.rig.arm
        original = arm.stop

        def timed_stop() -> None:
            called.append(time.perf_counter())
            original()

        setattr(arm, "stop", timed_stop)  # noqa: B010 (instance attribute: wraps the HAL call)
        load.start()
        with httpx.Client(base_url=server.url, timeout=10.0) as client:
            r = client.post("/api/login", json={"name": "operator", "password": "operator"})
            r.raise_for_status()
            headers = {"X-CSRF-Token": r.json()["csrf"]}
            client.post("/api/command", json={"text": "clear the shelf"}, headers=headers)
            time.sleep(1.0)  # the task starts: perception and planning join the load
            for i in range(presses):
                time.sleep(float(rng.uniform(0.1, 0.3)))
                n = len(called)
                pressed_ns.append(time.monotonic_ns())
                t0 = time.perf_counter()
                client.post("/api/stop", headers=headers).raise_for_status()
                t1 = time.perf_counter()
                if len(called) > n:
                    latencies.append((called[n] - t0) * 1e3)
                round_trips.append((t1 - t0) * 1e3)
                if i % 10 == 9:
                    client.post(
                        "/api/resume",
                        json={"name": "supervisor", "password": "supervisor"},
                        headers=headers,
                    )
                    client.post("/api/command", json={"text": "yes"}, headers=headers)
                if progress:
                    print(f"\rpress {i + 1}/{presses}", end="", flush=True)
        if progress:
            print()
        moving = server.station.snapshot().arm_moving
        setattr(arm, "stop", original)  # noqa: B010
        load.close()
    p99 = _pct(latencies, 99)
    extra: dict[str, Any] = {}
    if emulator is not None:
        ctl = _controller_latencies(emulator, pressed_ns)
        extra["controller_stop_ms"] = {
            "measured": len(ctl),
            "p50": _pct(ctl, 50),
            "p99": _pct(ctl, 99),
            "max": round(max(ctl), 2) if ctl else 0.0,
            "target_p99_ms": DOOSAN_TARGET_P99_MS,
            "meets_target": bool(ctl) and _pct(ctl, 99) <= DOOSAN_TARGET_P99_MS,
        }
    return {
        "arm": "doosan" if emulator is not None else "sim",
        **extra,
        "presses": presses,
        "measured": len(latencies),
        "stop_called_ms": {
            "p50": _pct(latencies, 50),
            "p99": p99,
            "max": round(max(latencies), 2) if latencies else 0.0,
        },
        "round_trip_ms": {"p50": _pct(round_trips, 50), "p99": _pct(round_trips, 99)},
        "target_p99_ms": TARGET_P99_MS,
        "meets_target": bool(latencies) and p99 <= TARGET_P99_MS,
        "arm_moving_after": moving,
        "load": {
            "llm": llm,
            "llm_calls": len(load.llm_calls),
            "llm_call_s": round(float(np.mean(load.llm_calls)), 2) if load.llm_calls else None,
            "tts": tts,
            "tts_syntheses": len(load.tts_calls),
            "tts_s": round(float(np.mean(load.tts_calls)), 2) if load.tts_calls else None,
            "stt_decodes": len(load.stt_calls),
            "stt_s": round(float(np.mean(load.stt_calls)), 2) if load.stt_calls else None,
            "errors": sorted(set(load.errors))[:5],
        },
    }


def _controller_latencies(emulator: Any, pressed_ns: list[int]) -> list[float]:
    """Each press to the first stop() the controller's program called after it (ms)."""
    if pressed_ns:
        last = pressed_ns[-1]
        emulator.wait_for(lambda e: e["kind"] == "stop" and e["t_ns"] >= last, 5.0)
    stops = sorted(e["t_ns"] for e in emulator.events() if e["kind"] == "stop")
    out = []
    for t in pressed_ns:
        after = next((s for s in stops if s >= t), None)
        if after is not None:
            out.append((after - t) / 1e6)
    return out


__all__ = ["DOOSAN_TARGET_P99_MS", "TARGET_P99_MS", "HalError", "bench_stop"]
