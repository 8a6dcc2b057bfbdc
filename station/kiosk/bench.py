"""``shelfmate bench stop``: STOP latency from the HTTP request to the HAL's ``arm.stop()``.

The kiosk runs for real (uvicorn on a free port, the live cell in real time, a
clearing task under way); the arm's ``stop`` is wrapped to timestamp its call.
Meanwhile the load threads keep the LLM (llama.cpp parses) and speech busy
(pyttsx3 syntheses in a loop, the kiosk's own TTS thread, and the kiosk's own
speech-to-text decoding a WAV in a loop). STOP is pressed from another process, as
the operator's browser does (a client in the kiosk's own process would add its own
waits for the kiosk's GIL to every press). Each press is timed, on the machine's
monotonic clock, from just before the client sends ``POST /api/stop`` to the moment
``arm.stop()`` is entered; with ``--arm doosan`` (the real backend against ``hw
emulate`` in its own process: no physics in the kiosk's process) also to the
emulated controller's own ``stop()``.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import threading
import time
from collections.abc import Iterator
from dataclasses import replace
from multiprocessing.connection import Connection
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import httpx
import numpy as np

from core.scene import Scene
from hal.errors import HalError
from interaction.errors import InteractionError
from interaction.llm import LlmParser
from station.kiosk.config import StationConfig, TtsConfig
from station.kiosk.live import StationError
from station.kiosk.server import KioskServer
from station.kiosk.speech import KioskSpeech

TARGET_P99_MS = 100.0
#: The presses start once every load loop has finished a call, or after this long.
WARM_TIMEOUT_S = 180.0
#: STOP press -> the (emulated) Doosan controller's stop() call.
DOOSAN_TARGET_P99_MS = 30.0
SENTENCE = (
    "Please take boxes three, four, one and two when I ask; box four holds up box three, "
    "so it comes off first. Is that OK?"
)


class _Load:
    """Background work: LLM parses, TTS syntheses and STT decodes in loops until stopped.

    The presses wait until every loop has finished one call (:meth:`wait_warm`), so the
    load is running, not still starting, while STOP is measured.
    """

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
            self.threads.append(
                threading.Thread(target=self._llm, args=(seed, boxes), name="llm", daemon=True)
            )
        if tts:
            self.threads.append(threading.Thread(target=self._tts, name="tts", daemon=True))
            self.threads.append(threading.Thread(target=self._stt, name="stt", daemon=True))

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def wait_warm(self, timeout_s: float) -> bool:
        """True once each loop has completed a call (or given up with an error)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            loops = [(self.llm_calls, "llm"), (self.tts_calls, "tts"), (self.stt_calls, "stt")]
            started = {t.name for t in self.threads}
            if all(
                calls or name not in started or any(e.startswith(name) for e in self.errors)
                for calls, name in loops
            ):
                return True
            time.sleep(0.1)
        return False

    def counts(self) -> tuple[int, int, int]:
        return len(self.llm_calls), len(self.tts_calls), len(self.stt_calls)

    def close(self) -> None:
        self.stop.set()
        for t in self.threads:
            t.join(timeout=60)

    def _llm(self, seed: int, boxes: int) -> None:
        """Parses in a loop on the shipped LLM worker (its own process)."""
        from interaction.llm import LlmWorker
        from sim.generator import generate_scene

        try:
            scene = generate_scene(seed, boxes)
            with LlmWorker() as worker:
                worker.submit(_load_model, timeout_s=120).result(120)
                while not self.stop.is_set():
                    t0 = time.perf_counter()
                    worker.submit(_parse_load, scene, timeout_s=30).result(60)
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
        """The kiosk's own speech-to-text (its worker process) decoding in a loop."""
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


def _load_model(parser: LlmParser) -> None:
    parser.load()


def _parse_load(parser: LlmParser, scene: Scene) -> object:
    return parser.parse("the box under the blue one please", scene, timeout_s=30)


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
    called_ns: list[int] = []
    with KioskServer(config) as server:
        load = _Load(llm=llm, tts=tts, seed=seed, boxes=boxes, speech=server.speech)
        arm = server.station.cell.rig.arm
        original = arm.stop

        def timed_stop() -> None:
            called_ns.append(time.monotonic_ns())
            original()

        setattr(arm, "stop", timed_stop)  # noqa: B010 (instance attribute: wraps the HAL call)
        load.start()
        warm = load.wait_warm(WARM_TIMEOUT_S)
        before = load.counts()
        try:
            pressed_ns, round_trips = _run_presser(server.url, presses, seed, progress)
        finally:
            during = tuple(b - a for a, b in zip(before, load.counts(), strict=True))
            snap = server.station.snapshot()
            moving = snap.arm_moving
            after = {"running": snap.running, "tip": snap.tip, "feedback": snap.feedback}
            after["hazards"] = [h["message"] for h in snap.hazards]
            setattr(arm, "stop", original)  # noqa: B010
            load.close()
    latencies = _stop_latencies(pressed_ns, called_ns)
    p99 = _pct(latencies, 99)
    extra: dict[str, Any] = {}
    if emulator is not None:
        ctl, sessions = _controller_latencies(emulator, pressed_ns)
        extra["controller_stop_ms"] = {
            "measured": len(ctl),
            "missed": len(pressed_ns) - len(ctl),
            "sessions": sessions,
            "p50": _pct(ctl, 50),
            "p99": _pct(ctl, 99),
            "max": round(max(ctl), 2) if ctl else 0.0,
            "target_p99_ms": DOOSAN_TARGET_P99_MS,
            "meets_target": bool(ctl)
            and len(ctl) == len(pressed_ns)
            and _pct(ctl, 99) <= DOOSAN_TARGET_P99_MS,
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
        "station_after": after,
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
            "warm_before_presses": warm,
            "calls_during_presses": dict(zip(("llm", "tts", "stt"), during, strict=True)),
        },
    }


def _presser(url: str, presses: int, seed: int, conn: Connection) -> None:
    """The operator's browser, in its own process: log in, start a clearing task, press
    STOP ``presses`` times 100-300 ms apart (the supervisor resumes every 10 presses).

    Sends ``("progress", i)`` after each press, then ``("done", pressed_ns,
    round_trip_ms)``, or ``("error", message)``. Times are ``time.monotonic_ns()``,
    one clock for every process on the machine.
    """
    rng = np.random.default_rng(seed)
    pressed_ns: list[int] = []
    round_trips: list[float] = []
    try:
        with httpx.Client(base_url=url, timeout=10.0) as client:
            r = client.post("/api/login", json={"name": "operator", "password": "operator"})
            r.raise_for_status()
            headers = {"X-CSRF-Token": r.json()["csrf"]}
            client.post("/api/command", json={"text": "clear the shelf"}, headers=headers)
            time.sleep(1.0)  # the task starts: perception and planning join the load
            for i in range(presses):
                time.sleep(float(rng.uniform(0.1, 0.3)))
                t0 = time.monotonic_ns()
                client.post("/api/stop", headers=headers).raise_for_status()
                round_trips.append((time.monotonic_ns() - t0) / 1e6)
                pressed_ns.append(t0)
                if i % 10 == 9:
                    client.post(
                        "/api/resume",
                        json={"name": "supervisor", "password": "supervisor"},
                        headers=headers,
                    )
                    client.post("/api/command", json={"text": "yes"}, headers=headers)
                conn.send(("progress", i + 1))
    except httpx.HTTPError as e:
        conn.send(("error", f"{type(e).__name__}: {e}"))
        return
    conn.send(("done", pressed_ns, round_trips))


def _run_presser(
    url: str, presses: int, seed: int, progress: bool
) -> tuple[list[int], list[float]]:
    """Run :func:`_presser` in a spawned process; its press times and round trips."""
    ctx = mp.get_context("spawn")
    ours, theirs = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_presser, args=(url, presses, seed, theirs), name="stop-presser")
    proc.start()
    theirs.close()
    try:
        while True:
            if not ours.poll(60.0):
                raise StationError("the STOP presser went quiet for 60 s")
            msg = ours.recv()
            if msg[0] == "progress":
                if progress:
                    print(f"\rpress {msg[1]}/{presses}", end="", flush=True)
                continue
            if progress:
                print()
            if msg[0] == "error":
                raise StationError(f"the STOP presser failed: {msg[1]}")
            return list(msg[1]), list(msg[2])
    except EOFError as e:
        raise StationError("the STOP presser died") from e
    finally:
        proc.join(timeout=10)
        if proc.is_alive():
            proc.kill()


def _stop_latencies(pressed_ns: list[int], called_ns: list[int]) -> list[float]:
    """Each press to the first ``arm.stop()`` after it and before the next press (ms)."""
    out = []
    ends = [*pressed_ns[1:], None]
    for t, end in zip(pressed_ns, ends, strict=True):
        after = next((c for c in called_ns if c >= t and (end is None or c < end)), None)
        if after is not None:
            out.append((after - t) / 1e6)
    return out


def _controller_latencies(emulator: Any, pressed_ns: list[int]) -> tuple[list[float], int]:
    """Each press to the first stop() the controller's program called after it and before
    the next press (ms); and how many client sessions the controller saw (1: the link
    never dropped)."""
    if pressed_ns:
        last = pressed_ns[-1]
        with contextlib.suppress(TimeoutError):  # a missing stop is counted, not fatal
            emulator.wait_for(lambda e: e["kind"] == "stop" and e["t_ns"] >= last, 5.0)
    events = emulator.events()
    stops = [e["t_ns"] for e in events if e["kind"] == "stop"]
    sessions = sum(1 for e in events if e["kind"] == "session_start")
    return _stop_latencies(pressed_ns, sorted(stops)), sessions


__all__ = ["DOOSAN_TARGET_P99_MS", "TARGET_P99_MS", "HalError", "bench_stop"]
