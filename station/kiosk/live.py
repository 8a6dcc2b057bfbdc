"""The live cell behind the kiosk: the demo's tree, ticked in real time on a thread.

:class:`LiveStation` builds a simulated rig on a :class:`~hal.clock.RealClock`
(a seeded scene; the person is the operator at the screen, so the simulated
person's tasks end when the kiosk's Done / Can't buttons say so), the cell (on the
wall clock, so workers' results arrive when they are ready), the tree of
:func:`bt.tree.build_tree`, a
:class:`~bt.runner.Runner` and a :class:`~bt.recording.ShiftLog` (with an MCAP
recorder into the log directory). A post-tick handler copies what the page
shows into a :class:`Snapshot` under a lock, so HTTP threads never read the
blackboard while the tree writes it.

Thread-safe methods: :meth:`type_text`, :meth:`speak`, :meth:`stop`, :meth:`resume`,
:meth:`task_done`, :meth:`task_cant`, :meth:`snapshot`.
"""

from __future__ import annotations

import contextlib
import itertools
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import py_trees
from py_trees.common import Access

from bt.cell import Cell, CellConfig
from bt.recording import ShiftLog
from bt.runner import Runner, TickInfo
from bt.tree import build_tree
from core.frames import Frame
from core.scene import Scene
from hal.clock import RealClock
from hal.errors import HalError, TaskRefused
from hal.factory import DeviceSpec, Rig, RigConfig, create_rig
from hal.interfaces import OperatorPanel
from hal.types import ArmState, PersonTask, TaskAnswer
from interaction.answers import task_answer
from logbook.recorder import Recorder, RecorderConfig
from perception.geometry import project
from perception.perceive import Perceiver
from plan.tasks import ExecPlan
from sim.generator import generate_scene
from station.kiosk.config import StationConfig

#: Box overlay colours (BGR) by role.
ROLE_BGR = {
    "robot": (230, 140, 30),
    "person": (40, 170, 40),
    "support": (0, 150, 255),
    "none": (200, 200, 200),
}
MAX_DIALOGUE = 300


class StationError(RuntimeError):
    """The live station could not start or is not running."""


@dataclass
class Snapshot:
    """What the page shows, copied after a tick (plain data; the frame by reference)."""

    t_s: float = 0.0
    tick: int = 0
    running: bool = False
    tip: str = ""
    feedback: str = ""
    hazards: list[dict[str, str]] = field(default_factory=list)
    #: None: the arm's state cannot be read (a real arm's lost link), so nobody can
    #: say it is not moving.
    arm_moving: bool | None = False
    #: The cup's position (shelf frame, m): drawn in the view (the simulated arm is not
    #: rendered by the camera).
    tcp_m: tuple[float, float, float] | None = None
    dialogue: list[dict[str, Any]] = field(default_factory=list)
    task: dict[str, Any] | None = None
    person_steps: list[dict[str, Any]] = field(default_factory=list)
    plan: dict[str, Any] | None = None
    scene: Scene | None = None
    point: tuple[float, float, float] | None = None
    frame: Frame | None = None
    refused: int = 0


class LiveStation:
    """The tree on a simulated cell in real time, driven from the kiosk."""

    def __init__(
        self,
        config: StationConfig,
        *,
        perceiver: Perceiver | None = None,
        on_said: Callable[[int, str], None] | None = None,
    ) -> None:
        self.config = config
        self.perceiver = perceiver
        #: Called (on the tick thread) with (seq, text) for each sentence the robot says.
        self.on_said = on_said
        self._snap = Snapshot()
        self._lock = threading.Lock()
        self._ready = threading.Event()
        self._closing = False
        self._error: BaseException | None = None
        self._thread: threading.Thread | None = None
        self._cell: Cell | None = None
        self._runner: Runner | None = None
        self._seq = itertools.count(1)
        self._events_seen = 0
        self._last_view_s = -1e9
        self.log_path: Path | None = None
        #: Wrapped around the HAL's stop by the STOP benchmark (called after it).
        self.stop_listeners: list[Callable[[], None]] = []

    # --- lifecycle -----------------------------------------------------------------
    def start(self, timeout_s: float = 120.0) -> None:
        """Start the cell's thread; returns once the first tick ran."""
        self._thread = threading.Thread(target=self._main, name="live-cell", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise StationError(f"the cell did not start within {timeout_s:.0f} s")
        if self._error is not None:
            raise StationError(f"the cell failed to start: {self._error}") from self._error

    def close(self) -> None:
        self._closing = True
        if self._runner is not None:
            self._runner.stop()
        if self._thread is not None:
            self._thread.join(timeout=30)

    @property
    def cell(self) -> Cell:
        if self._cell is None:
            raise StationError("the cell is not running")
        return self._cell

    def _rig_config(self) -> RigConfig:
        """The simulated cell; with a calibration, the robot believes it (the simulated
        truth stays the design pose, so the difference is the calibration's error).
        Backend ``real``: the Doosan arm and cup, the RealSense (or a recording), and
        the station's person (:meth:`_real_rig_config`)."""
        if self.config.backend == "real":
            return self._real_rig_config()
        camera: dict[str, Any] = {}
        arm: dict[str, Any] = {}
        cal = self.config.load_calibration()
        if cal is not None:
            camera = {"calibrated_T_shelf_cam": cal.T_shelf_cam, "intrinsics": cal.intrinsics}
            arm = {"calibrated_T_shelf_base": cal.T_shelf_base}
        camera_spec = DeviceSpec(settings=camera)
        if self.config.camera.recording:
            camera_spec = self._recording_camera()
        return RigConfig(
            camera=camera_spec,
            arm=DeviceSpec(settings=arm),
            operator=DeviceSpec(settings={"manual": True}),
        )

    def _real_rig_config(self) -> RigConfig:
        """The real cell: every device real (a recording may stand in for the camera)."""
        cal = self.config.load_calibration()
        assert cal is not None  # the config requires one for backend real
        a = self.config.arm
        host, port = a.host_port()
        arm = {
            "host": host,
            "port": port,
            "calibrated_T_shelf_base": cal.T_shelf_base,
            "tcp_name": a.tcp_name,
            "tcp_offset_mm": a.tcp_offset_mm,
            "valve_do": a.valve_do,
            "vacuum_di": a.vacuum_di,
        }
        if self.config.camera.recording:
            camera = self._recording_camera()
        else:
            settings = {"serial": self.config.camera.serial, "calibration": self.config.calibration}
            camera = DeviceSpec(backend="realsense", settings=settings)
        return RigConfig(
            camera=camera,
            arm=DeviceSpec(backend="doosan", settings=arm),
            suction=DeviceSpec(backend="doosan"),
            operator=DeviceSpec(backend="station"),
        )

    def _recording_camera(self) -> DeviceSpec:
        """The RealSense driver playing the configured recording at its pace, looping;
        its pose from the station's calibration, else the one recorded beside it."""
        from hal.realsense.record import calibration_path

        recording = Path(self.config.camera.recording)
        calibration = self.config.calibration or str(calibration_path(recording))
        settings = {"file": str(recording), "real_time": True, "loop": True}
        return DeviceSpec(backend="realsense", settings={**settings, "calibration": calibration})

    def _main(self) -> None:
        try:
            real = self.config.backend == "real"
            scene = None if real else generate_scene(self.config.seed, self.config.boxes)
            # The model loads before any device link opens: importing torch holds the
            # GIL for half a second at a time, which a controller's heartbeat cannot wait.
            self.perceiver = self.perceiver or Perceiver()
            rig = create_rig(self._rig_config(), scene=scene, clock=RealClock())
            with rig:
                self._run(rig)
        except BaseException as e:
            self._error = e
            self._ready.set()
            with self._lock:
                self._snap.running = False
            if not isinstance(e, Exception):
                raise

    def _run(self, rig: Rig) -> None:
        assert self.perceiver is not None
        cell = Cell(rig, CellConfig(roles=self.config.roles), self.perceiver)
        tree = build_tree(cell)
        runner = Runner(cell, tree)
        recorder = None
        log_dir = self.config.log_path
        if log_dir is not None:
            log_dir.mkdir(parents=True, exist_ok=True)
            stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S")
            self.log_path = log_dir / f"station-{stamp}-seed{self.config.seed}.mcap"
            recorder = Recorder(
                RecorderConfig(
                    path=self.log_path,
                    metadata={"station": "kiosk", "seed": str(self.config.seed)},
                )
            )
        shift_log = ShiftLog(cell, recorder)
        runner.add_handler(shift_log)
        runner.add_handler(self._after_tick)
        self._cell, self._runner = cell, runner
        bb = py_trees.blackboard.Client(name="kiosk")
        for key in ("scene", "plan", "point"):
            bb.register_key(key, access=Access.READ)
        self._bb = bb
        try:
            runner.tick_once()
            self._ready.set()
            runner.run(lambda: self._closing, max_s=1e9)
        finally:
            with self._lock:
                self._snap.running = False
            shift_log.close({"t_s": cell.clock.now(), "station": "kiosk"})
            cell.close()
            py_trees.blackboard.Blackboard.clear()

    # --- after every tick (the cell's thread) ---------------------------------------
    def _after_tick(self, tree: py_trees.trees.BehaviourTree, info: TickInfo) -> None:
        cell = self.cell
        now = cell.clock.now()
        if now - self._last_view_s >= 1.0 / self.config.camera.view_hz:
            self._last_view_s = now
            cell.stream.request()  # captured before the next tick: the live view
        events = self._shift_events()
        new = []
        for topic, payload in events:
            if topic != "/dialogue":
                continue
            entry = {
                "seq": next(self._seq),
                "t_s": round(float(payload["t_s"]), 2),
                "kind": payload["kind"],
                "text": payload["text"],
                "source": payload["source"],
            }
            new.append(entry)
        op = cell.rig.operator
        st = op.state()
        plan: ExecPlan | None = self._bb.plan
        scene: Scene | None = self._bb.scene
        tip = tree.root.tip()
        try:
            arm: ArmState | None = cell.rig.arm.state()
        except HalError:  # a real arm's lost link: the tree's guard has it; show the rest
            arm = None
        refused = tuple(a for a in st.answers if a.outcome == "cant")
        task = None
        if st.task is not None:
            task = {
                "kind": st.task.kind,
                "box": st.task.box_id,
                "since_s": round(st.task.given_s, 2),
            }
        with self._lock:
            s = self._snap
            s.t_s, s.tick, s.running = now, info.tick, True
            s.tip = tip.name if tip is not None else ""
            s.feedback = tip.feedback_message if tip is not None else ""
            s.hazards = [{"kind": h.kind, "message": h.message} for h in cell.hazards.active()]
            s.arm_moving = None if arm is None else bool(arm.moving)
            if arm is not None:
                s.tcp_m = arm.tcp.position_m
            s.dialogue = (s.dialogue + new)[-MAX_DIALOGUE:]
            s.task = task
            done = tuple(a for a in st.answers if a.outcome == "done")
            s.person_steps = _person_steps(plan, done, st.task, refused)
            s.plan = None if plan is None else plan.to_json()
            s.scene, s.point, s.frame = scene, self._bb.point, cell.stream.latest
            s.refused = len(refused)
        if self.on_said is not None:
            for e in new:
                if e["source"] == "robot":
                    self.on_said(e["seq"], e["text"])

    def _shift_events(self) -> list[tuple[str, dict[str, Any]]]:
        runner = self._runner
        assert runner is not None
        log = next(h for h in runner.handlers if isinstance(h, ShiftLog))
        events = log.events[self._events_seen :]
        self._events_seen = len(log.events)
        return events

    # --- inputs (any thread) ------------------------------------------------------------
    def type_text(self, text: str) -> None:
        self.cell.type_text(text)

    def speak(self, text: str) -> None:
        """What the microphone heard: the person said it (source "speech" in the log).

        "Done" or "I can't" said while the person has a task answers that task, as the
        buttons would (interaction.answers: whole short utterances only).
        """
        panel = self._panel()
        task = self.cell.rig.operator.state().task
        outcome = task_answer(text) if task is not None else None
        if task is not None and outcome is not None:
            with contextlib.suppress(TaskRefused):  # the task ended meanwhile
                panel.answer(task.task_id, outcome, source="speech")
        panel.hear(text, source="speech")

    def stop(self) -> None:
        """Stop the arm now (the HAL's stop), latch the e-stop in the tree, withdraw the
        person's task."""
        cell = self.cell
        cell.rig.arm.stop()
        for fn in self.stop_listeners:
            fn()
        cell.press_stop()
        # Everybody stops: the person's unfinished task is taken back (the tree asks
        # again after the resume; its interrupted PersonStep cannot withdraw it).
        op = cell.rig.operator
        if isinstance(op, OperatorPanel):
            op.withdraw()

    def resume(self) -> None:
        self.cell.press_resume()

    def task_done(self, box: int | None = None, kind: str | None = None) -> PersonTask:
        return self._person(box, kind, done=True)

    def task_cant(self, box: int | None = None, kind: str | None = None) -> PersonTask:
        return self._person(box, kind, done=False)

    def _panel(self) -> OperatorPanel:
        op = self.cell.rig.operator
        if not isinstance(op, OperatorPanel):
            raise StationError(
                f"the person ({type(op).__name__}) takes no input from the kiosk: "
                "configure the station's person or the manual simulated person"
            )
        return op

    def _person(self, box: int | None, kind: str | None, *, done: bool) -> PersonTask:
        panel, op = self._panel(), self.cell.rig.operator
        current = op.state().task
        if current is None:
            raise TaskRefused("there is no task for you right now")
        if box is not None and current.box_id != box:
            raise TaskRefused(f"your task is box {current.box_id}, not box {box}")
        if kind is not None and current.kind != kind:
            raise TaskRefused(f"your task is to {current.kind} box {current.box_id}, not {kind} it")
        return panel.answer(current.task_id, "done" if done else "cant")

    # --- what the page shows -------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        with self._lock:
            s = self._snap
            return Snapshot(**{k: getattr(s, k) for k in s.__dataclass_fields__})

    def wait(self, pred: Callable[[Snapshot], bool], timeout_s: float) -> Snapshot:
        """Poll the snapshot until ``pred`` holds (tests, benchmarks); raises TimeoutError."""
        deadline = time.monotonic() + timeout_s
        while True:
            s = self.snapshot()
            if pred(s):
                return s
            if time.monotonic() > deadline:
                raise TimeoutError(f"condition not met within {timeout_s} s (tip {s.tip!r})")
            time.sleep(0.05)


def _person_steps(
    plan: ExecPlan | None,
    done: tuple[TaskAnswer, ...],
    current: PersonTask | None,
    refused: tuple[TaskAnswer, ...],
) -> list[dict[str, Any]]:
    if plan is None:
        return []
    done_keys = [(t.kind, t.box_id) for t in done]
    refused_keys = {(t.kind, t.box_id) for t in refused}
    out = []
    for s in plan.steps:
        if s.agent != "human":
            continue
        key = ("hold" if s.action == "hold" else "extract", s.box)
        if current is not None and (current.kind, current.box_id) == key:
            state = "current"
        elif key in done_keys:
            state = "done"
        elif key in refused_keys:
            state = "refused"
        else:
            state = "waiting"
        out.append({"step": s.step_id, "action": s.action, "box": s.box, "state": state})
    return out


def box_roles(plan: dict[str, Any] | None) -> dict[int, str]:
    """Role of each box in the plan: robot, person or support (held)."""
    roles: dict[int, str] = {}
    if plan is None:
        return roles
    for s in plan["steps"]:
        if s["action"] == "hold":
            roles[s["box"]] = "support"
        elif s["box"] not in roles:
            roles[s["box"]] = "robot" if s["agent"] == "robot" else "person"
    return roles


def render_view(snap: Snapshot, *, quality: int = 80) -> bytes:
    """The latest camera frame with box overlays, as JPEG (a placeholder without a frame)."""
    frame = snap.frame
    img: np.ndarray
    if frame is None:
        img = np.full((640, 480, 3), 40, np.uint8)
        cv2.putText(img, "no camera frame yet", (60, 320), 0, 0.9, (220, 220, 220), 2)
    else:
        img = cv2.cvtColor(np.ascontiguousarray(frame.color), cv2.COLOR_RGB2BGR)
        _draw_boxes(img, frame, snap)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise StationError("JPEG encoding failed")
    return bytes(buf.tobytes())


def _draw_boxes(img: np.ndarray, frame: Frame, snap: Snapshot) -> None:
    scene = snap.scene
    if scene is None:
        _draw_cup(img, frame, snap)
        return
    roles = box_roles(snap.plan)
    target = snap.plan.get("target") if snap.plan else None
    current = snap.task["box"] if snap.task else None
    for b in scene.boxes:
        cx, cy, cz = b.position
        w, d, h = b.size
        y = cy - d / 2
        corners = np.array(
            [
                [cx - w / 2, y, cz - h / 2],
                [cx + w / 2, y, cz - h / 2],
                [cx + w / 2, y, cz + h / 2],
                [cx - w / 2, y, cz + h / 2],
            ]
        )
        uv = project(frame, corners).round().astype(np.int32)
        role = roles.get(b.id, "none")
        colour = ROLE_BGR[role]
        thick = 4 if b.id in (target, current) else 2
        cv2.polylines(img, [uv.reshape(-1, 1, 2)], True, colour, thick)
        if b.id in (target, current):
            cv2.polylines(img, [uv.reshape(-1, 1, 2)], True, (0, 0, 255), 1)
        centre = tuple(int(v) for v in uv.mean(axis=0))
        label = str(b.id)
        (tw, th), _ = cv2.getTextSize(label, 0, 0.8, 2)
        x0, y0 = centre[0] - tw // 2 - 4, centre[1] - th // 2 - 4
        cv2.rectangle(img, (x0, y0), (x0 + tw + 8, y0 + th + 8), colour, -1)
        cv2.putText(img, label, (x0 + 4, y0 + th + 4), 0, 0.8, (0, 0, 0), 2)
        if b.id == target:
            cv2.putText(img, "target", (x0 - 10, y0 - 6), 0, 0.6, (0, 0, 255), 2)
    if snap.point is not None:
        u, v = project(frame, np.array([snap.point]))[0]
        cv2.drawMarker(img, (int(u), int(v)), (255, 0, 255), cv2.MARKER_CROSS, 28, 3)
    _draw_cup(img, frame, snap)


def _draw_cup(img: np.ndarray, frame: Frame, snap: Snapshot) -> None:
    """The suction cup as a ring, where the arm reports it (the camera shows the arm)."""
    if snap.tcp_m is None:
        return
    uv = project(frame, np.array([snap.tcp_m]))[0]
    k = frame.intrinsics
    if not (0 <= uv[0] < k.width and 0 <= uv[1] < k.height):
        return
    centre = (int(uv[0]), int(uv[1]))
    colour = ROLE_BGR["robot"]
    cv2.circle(img, centre, 14, (255, 255, 255), 5)
    cv2.circle(img, centre, 14, colour, 3)
    cv2.putText(img, "cup", (centre[0] + 18, centre[1] + 6), 0, 0.6, (255, 255, 255), 2)
