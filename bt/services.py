"""What the tree's behaviours lean on: workers, the camera stream, hazards, the outbox.

- :class:`Workers` runs long work (perception, planning) off the tick: threads for
  perception (the model releases the GIL), one spawned process for planning
  (PyBullet holds the GIL, and the BRG forks its own workers). In *lockstep* mode
  (simulated clock) every job also has a modelled latency in clock time: its result
  is handed over when the clock has passed ``submit + latency_s`` and the job is
  done; the runner waits for due jobs *between* ticks, so a simulated shift makes
  the same decisions on every run however fast the machine is.
- :class:`CameraStream` captures frames between ticks (on request, and every
  ``monitor_period_s`` to watch the shelf), so no render or driver read happens
  inside ``update()``.
- :class:`Hazards` latches reasons to stop (e-stop, arm fault, stale frames,
  unexpected box motion); only a person's resume clears them.
- :class:`Outbox` collects what behaviours report (dialogue, tasks, work, plans)
  for the recorder, which runs after the tick.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.util import Finalize
from typing import Any

import numpy as np
import numpy.typing as npt

from core.frames import Frame
from core.scene import Scene
from hal.clock import Clock
from hal.errors import CameraError, HalError
from hal.interfaces import RGBDCamera
from perception.geometry import project


class Job:
    """A piece of work started off the tick; poll ``ready()`` from ``update()``."""

    def __init__(self, kind: str, future: cf.Future[Any], ready_at_s: float) -> None:
        self.kind = kind
        self.future = future
        self.ready_at_s = ready_at_s
        self.cancelled = False

    def ready(self, now_s: float) -> bool:
        return self.future.done() and now_s + 1e-9 >= self.ready_at_s

    def result(self) -> Any:
        """The job's value; re-raises the job's exception."""
        return self.future.result()

    def cancel(self) -> None:
        self.cancelled = True
        self.future.cancel()


_PLANNER: cf.ProcessPoolExecutor | None = None
_PLANNER_LOCK = threading.Lock()


def planner_pool() -> cf.ProcessPoolExecutor:
    """The planning process, started once per program and shared by every cell.

    It is shut down when its program exits, before multiprocessing joins the child
    processes (a multiprocessing finalizer, not atexit: in a program that is itself
    a multiprocessing worker, the join comes first and would wait for it forever).
    """
    global _PLANNER  # noqa: PLW0603 - one planning process per program, by design
    with _PLANNER_LOCK:
        if _PLANNER is None:
            _PLANNER = cf.ProcessPoolExecutor(
                max_workers=1, mp_context=multiprocessing.get_context("spawn")
            )
            # Priority above the queues' own finalizers (10): they must still feed it.
            Finalize(None, _PLANNER.shutdown, kwargs={"cancel_futures": True}, exitpriority=100)
            # The pool starts its process on the first submit: do it now, so that
            # spawning a process is not part of the first planning tick.
            _PLANNER.submit(int)
        return _PLANNER


def reset_planner(*, terminate: bool = False) -> None:
    """Replace a broken planning process (it crashed) with a new one on next use.

    ``terminate``: end a process that still works (it hung): shutting a pool down
    does not stop the call it is running, and the next plan would wait behind it.
    """
    global _PLANNER  # noqa: PLW0603
    with _PLANNER_LOCK:
        if _PLANNER is not None:
            # Python 3.11 has no public way to end a pool's busy workers (3.14 adds
            # terminate_workers); its process table is the only handle on them.
            busy = list(getattr(_PLANNER, "_processes", {}).values()) if terminate else []
            for process in busy:
                process.terminate()
            _PLANNER.shutdown(wait=False, cancel_futures=True)
        _PLANNER = None


class Workers:
    """Thread and process pools, with modelled latencies in lockstep mode."""

    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.lockstep = clock.lockstep
        self._threads = cf.ThreadPoolExecutor(max_workers=2, thread_name_prefix="shelfmate-job")
        self._jobs: list[Job] = []
        self._lock = threading.Lock()
        planner_pool()  # started before the first tick, not inside it

    def submit(
        self,
        kind: str,
        fn: Callable[..., Any],
        *args: Any,
        latency_s: float,
        process: bool = False,
    ) -> Job:
        pool: cf.Executor = planner_pool() if process else self._threads
        now = self.clock.now()
        try:
            future = pool.submit(fn, *args)
        except cf.BrokenExecutor:
            reset_planner()
            future = planner_pool().submit(fn, *args)
        job = Job(kind, future, now + latency_s if self.lockstep else now)
        with self._lock:
            self._jobs.append(job)
        return job

    def barrier(self) -> None:
        """Lockstep: wait for every job that is due by now (called between ticks)."""
        if not self.lockstep:
            return
        now = self.clock.now()
        with self._lock:
            self._jobs = [j for j in self._jobs if not (j.future.done() or j.cancelled)]
            due = [j for j in self._jobs if j.ready_at_s <= now + 1e-9]
        cf.wait([j.future for j in due])

    def shutdown(self) -> None:
        for j in self._jobs:
            j.cancel()
        self._threads.shutdown(wait=True, cancel_futures=True)


@dataclass
class FrameTicket:
    """A request for a fresh frame; filled between ticks."""

    frame: Frame | None = None
    error: str | None = None

    @property
    def done(self) -> bool:
        return self.frame is not None or self.error is not None


class CameraStream:
    """Frames captured between ticks: on request, and periodically to watch the shelf."""

    def __init__(self, camera: RGBDCamera, clock: Clock, *, monitor_period_s: float) -> None:
        self.camera = camera
        self.clock = clock
        self.monitor_period_s = monitor_period_s
        self.latest: Frame | None = None
        self.last_ok_s: float = clock.now()
        self.last_error: str | None = None
        self._tickets: list[FrameTicket] = []
        self._last_capture_s = -1e9
        self._listeners: list[Callable[[Frame], None]] = []

    def request(self) -> FrameTicket:
        t = FrameTicket()
        self._tickets.append(t)
        return t

    def on_frame(self, fn: Callable[[Frame], None]) -> None:
        self._listeners.append(fn)

    def age_s(self) -> float:
        return self.clock.now() - self.last_ok_s

    def service(self) -> None:
        """Capture when asked or when the watch period is up (between ticks)."""
        now = self.clock.now()
        if not self._tickets and now - self._last_capture_s < self.monitor_period_s:
            return
        self._last_capture_s = now
        try:
            frame = self.camera.read()
        except (CameraError, HalError) as e:
            self.last_error = f"{type(e).__name__}: {e}"
            for t in self._tickets:
                t.error = self.last_error
            self._tickets = []
            return
        if self.latest is not None and frame.seq == self.latest.seq:
            self.last_error = "camera: no new frame (stream frozen)"
        else:
            self.latest, self.last_ok_s, self.last_error = frame, frame.t_s, None
            for fn in self._listeners:
                fn(frame)
        for t in self._tickets:
            t.frame = frame
        self._tickets = []


@dataclass(frozen=True)
class Hazard:
    kind: str  # estop | arm_fault | stale_frame | unexpected_motion | vacuum_lost
    message: str
    t_s: float


class Hazards:
    """Latched reasons to stop. Raising is idempotent per kind; clearing is a person's call."""

    def __init__(self) -> None:
        self._active: dict[str, Hazard] = {}
        self._lock = threading.Lock()
        #: Every hazard latched this shift, in order (a kind again after a clear, too).
        self.history: list[Hazard] = []

    def raise_(self, kind: str, message: str, t_s: float) -> bool:
        """Latch a hazard; True when it is new."""
        with self._lock:
            if kind in self._active:
                return False
            h = Hazard(kind, message, t_s)
            self._active[kind] = h
            self.history.append(h)
            return True

    def active(self) -> list[Hazard]:
        with self._lock:
            return list(self._active.values())

    def any(self) -> bool:
        with self._lock:
            return bool(self._active)

    def clear(self, kind: str) -> None:
        with self._lock:
            self._active.pop(kind, None)


@dataclass
class Outbox:
    """Events for the log, drained after each tick: (topic, payload) pairs."""

    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)

    def put(self, topic: str, payload: dict[str, Any]) -> None:
        self.events.append((topic, payload))

    def drain(self) -> list[tuple[str, dict[str, Any]]]:
        out, self.events = self.events, []
        return out


#: box id -> (face region in the image, its reference depth in metres)
WatchRegions = dict[int, tuple[npt.NDArray[np.bool_], float]]


class MotionMonitor:
    """Watches the front faces of the boxes nobody is working on for unexpected motion.

    The reference is the depth at each box's face region in the frame of the last
    verified perception; a later frame whose median depth there differs by more
    than ``threshold_m`` (or whose region lost most of its depth) flags the box.
    Regions of boxes being worked on are skipped. The robot arm in front of a face
    is nearer than the face: an occluder, not motion.
    """

    def __init__(self, threshold_m: float = 0.03) -> None:
        self.threshold_m = threshold_m
        self._ref: WatchRegions = {}

    def regions(self, frame: Frame, scene: Scene) -> WatchRegions:
        """The boxes to watch and their reference depth: those whose face region is one
        flat face in this frame at the depth the scene puts the face (a region that
        mixes depths, as an inferred box's does, cannot tell motion apart, and one
        hidden by something in front of it shows no face). Pure; run it with the
        perception job."""
        out: WatchRegions = {}
        T_cam_shelf = np.linalg.inv(np.asarray(frame.T_shelf_cam, dtype=np.float64))
        for box in scene.boxes:
            front_y = box.extent_y()[0]
            mask = face_mask(frame, box.position, box.size, front_y)
            vals = frame.depth_m[mask]
            vals = vals[np.isfinite(vals)]
            if vals.size < max(20, 0.3 * mask.sum()):
                continue
            q25, q50, q75 = np.percentile(vals, [25, 50, 75])
            # The region must show the face itself, not something passing in front of
            # it (a carried box): that reference would flag the face once it passes.
            centre = T_cam_shelf @ np.array([box.position[0], front_y, box.position[2], 1.0])
            on_face = abs(float(q50) - float(centre[2])) <= self.threshold_m
            if on_face and q75 - q25 <= self.threshold_m / 3:
                out[box.id] = (mask, float(q50))
        return out

    def watch(self, regions: WatchRegions) -> None:
        self._ref = regions

    def clear(self) -> None:
        self._ref = {}

    def moved(self, frame: Frame, ignore: set[int]) -> list[int]:
        """Boxes whose face moved. Pixels now much nearer than the face are an occluder
        in front of it (a box being pulled out, an arm) and are not counted; a face
        hidden that way for the most part is not judged at all."""
        out = []
        for box_id, (mask, d_ref) in self._ref.items():
            if box_id in ignore:
                continue
            vals = frame.depth_m[mask]
            vals = vals[np.isfinite(vals) & (vals > d_ref - self.threshold_m)]
            if vals.size < 0.3 * mask.sum():
                continue  # mostly occluded
            if abs(float(np.median(vals)) - d_ref) > self.threshold_m:
                out.append(box_id)
        return out


def face_mask(
    frame: Frame,
    centre_m: tuple[float, float, float],
    size_m: tuple[float, float, float],
    y_front_m: float,
    shrink: float = 0.6,
) -> npt.NDArray[np.bool_]:
    """Pixels of the central part of a box's front face (a shrunken rectangle)."""
    k = frame.intrinsics
    hx, hz = size_m[0] * shrink / 2, size_m[2] * shrink / 2
    corners = np.array(
        [
            [centre_m[0] + sx * hx, y_front_m, centre_m[2] + sz * hz]
            for sx in (-1, 1)
            for sz in (-1, 1)
        ]
    )
    uv = project(frame, corners)
    u, v = uv[:, 0], uv[:, 1]
    mask = np.zeros((k.height, k.width), dtype=bool)
    u0, u1 = int(max(0, np.floor(u.min()))), int(min(k.width, np.ceil(u.max())))
    v0, v1 = int(max(0, np.floor(v.min()))), int(min(k.height, np.ceil(v.max())))
    if u1 > u0 and v1 > v0:
        mask[v0:v1, u0:u1] = True
    return mask
