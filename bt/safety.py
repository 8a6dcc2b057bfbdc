"""Inputs and the safety guard: what runs first on every tick, above the mission.

The guard is a priority branch: while any hazard is latched, the "safety stop"
branch runs and the mission below it is interrupted (its running behaviours are
terminated, which cancels their skills and stops the arm within the tick).
Nothing moves again until a person resumes and every cause is gone.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status

from bt.base import CellBehaviour
from bt.mission import finish_task
from hal.errors import HalError
from hal.interfaces import Arm, Suction
from interaction.parser import parse
from interaction.types import Intent


class ReadInputs(CellBehaviour):
    """Take what the person said or typed; act on stop and resume at once.

    SUCCESS always. Writes ``inbox`` (other sentences, in order) and ``resume``.
    "stop" (said, typed or the STOP button) latches the e-stop hazard.
    """

    keys = ("inbox", "resume")

    def update(self) -> Status:
        texts = [(u.text, u.source) for u in self.cell.rig.operator.heard()]
        # The STOP button and typed text come from the kiosk (logged as /input).
        while not self.cell.inputs.empty():
            kind, text = self.cell.inputs.get_nowait()
            self.cell.outbox.put("/input", {"t_s": self.now(), "kind": kind, "text": text})
            if kind == "stop":
                self._stop("the STOP button")
            elif kind == "resume":
                self.bb.resume = True
            else:
                texts.append((text, "text"))
        for text, source in texts:
            self.cell.outbox.put(
                "/dialogue",
                {
                    "t_s": self.now(),
                    "kind": "heard",
                    "text": text,
                    "source": source,
                    "act": None,
                    "latency_ms": None,
                    "stt_ms": None,
                    "llm_ms": None,
                },
            )
            intent = parse(text).intent
            if intent is Intent.STOP:
                self._stop(f'"{text}"')
            elif intent is Intent.RESUME:
                self.bb.resume = True
            else:
                self.bb.inbox = [*self.bb.inbox, text]
        return Status.SUCCESS

    def _stop(self, why: str) -> None:
        self.cell.arm.stop()  # at once, before the guard's branch even runs
        self.cell.hazards.raise_("estop", f"stop requested by {why}", self.now())


class CheckHazards(CellBehaviour):
    """Latch hazards: arm or suction fault, stale camera frames, unexpected box motion.

    SUCCESS always (the guard acts on what this latched).
    """

    def update(self) -> Status:
        cell, now = self.cell, self.now()
        for kind, device in (("arm_fault", cell.rig.arm), ("vacuum_lost", cell.rig.suction)):
            try:
                device.check()
            except HalError as e:
                cell.hazards.raise_(kind, f"{type(e).__name__}: {e}", now)
                if kind == "vacuum_lost" and cell.robot_box is not None:
                    cell.dropped.add(cell.robot_box)
        age = cell.stream.age_s()
        if age > cell.config.max_frame_age_s:
            cell.hazards.raise_(
                "stale_frame",
                f"no new camera frame for {age:.1f} s ({cell.stream.last_error or 'no error'})",
                now,
            )
        if cell.moved_boxes:
            ids = ", ".join(map(str, cell.moved_boxes))
            cell.hazards.raise_("unexpected_motion", f"box {ids} moved unexpectedly", now)
        return Status.SUCCESS


class HazardLatched(CellBehaviour):
    """SUCCESS while any hazard is latched, else FAILURE (a condition)."""

    def update(self) -> Status:
        hazards = self.cell.hazards.active()
        if not hazards:
            return Status.FAILURE
        self.feedback_message = "; ".join(h.message for h in hazards)
        return Status.SUCCESS


class SafeStop(CellBehaviour):
    """Hold the cell still until a person resumes and every cause is gone.

    RUNNING while stopped; SUCCESS once resumed (the mission then starts over from
    recovery and perception). Reads and clears ``resume``. Each hazard goes to the
    log as raised when the stop begins and cleared when resumed. A resume that could
    not clear a cause (the camera still sends nothing new, the arm's link is gone:
    the device still reports its fault once reset), with the cell stopped for
    ``give_up_stopped_s``: the task is given up (``goal`` and the task's keys cleared,
    so no later resume restarts it); the cell stays stopped.
    """

    keys = ("resume", "goal", "request", "accepted", "roles", "plan")

    def initialise(self) -> None:
        self._since_s = self.now()
        self._left = ""
        cell = self.cell
        cell.arm.stop()
        active = cell.hazards.active()
        for h in active:
            cell.outbox.put(
                "/faults",
                {"t_s": h.t_s, "kind": h.kind, "message": h.message, "state": "raised"},
            )
        why = "; ".join(h.message for h in active)
        cell.say("stopped", why=why)
        self.bb.resume = False

    def update(self) -> Status:
        if not self.bb.resume:
            self.feedback_message = "stopped; waiting for a person to resume"
            self._give_up_if_stuck()
            return Status.RUNNING
        self.bb.resume = False
        left = self._clear_what_can_be_cleared()
        if left:
            self._left = left
            self.cell.say("cannot_resume", left=left)
            return Status.RUNNING
        self.cell.moved_boxes = []
        self.cell.monitor.clear()
        self.cell.say("resuming")
        return Status.SUCCESS

    def _give_up_if_stuck(self) -> None:
        stopped_s = self.now() - self._since_s
        goal = self.bb.goal
        if not self._left or goal is None or stopped_s < self.cell.config.give_up_stopped_s:
            return
        self.cell.say("give_up_stopped", seconds=f"{stopped_s:.0f}", left=self._left)
        finish_task(self.cell, goal, "failed", f"stopped for {stopped_s:.0f} s: {self._left}")
        self.bb.goal, self.bb.request, self.bb.accepted = None, None, None
        self.bb.roles, self.bb.plan = None, None

    def _clear_what_can_be_cleared(self) -> str:
        cell, left = self.cell, []
        for h in cell.hazards.active():
            if h.kind == "stale_frame" and cell.stream.age_s() > cell.config.max_frame_age_s:
                left.append("the camera still sends no new frames")
                continue
            if h.kind in ("arm_fault", "vacuum_lost"):
                still = _reset(cell.rig.arm, "arm") or _reset(cell.rig.suction, "suction cup")
                if still:  # a link that is gone: a resume cannot bring it back
                    left.append(still)
                    continue
            cell.hazards.clear(h.kind)
            cell.outbox.put(
                "/faults",
                {"t_s": self.now(), "kind": h.kind, "message": h.message, "state": "cleared"},
            )
        return "; ".join(left)


def _reset(device: Arm | Suction, name: str) -> str:
    """Clear a device's latched fault (a person's decision, taken by saying resume);
    what is still wrong with it afterwards ("" when nothing)."""
    try:
        device.reset_fault()
        device.check()
    except HalError as e:
        return f"the {name} still reports {type(e).__name__}: {e}"
    return ""


def guard(
    cell_stop: py_trees.behaviour.Behaviour,
    mission: py_trees.behaviour.Behaviour,
    condition: py_trees.behaviour.Behaviour,
) -> py_trees.composites.Selector:
    """The priority branch: the safety stop above the mission."""
    stop = py_trees.composites.Sequence(
        "safety stop", memory=False, children=[condition, cell_stop]
    )
    return py_trees.composites.Selector("guard", memory=False, children=[stop, mission])
