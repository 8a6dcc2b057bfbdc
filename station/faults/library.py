"""The fault library: named, seeded injections, each made of HAL configuration only.

A :class:`FaultClass` turns a scenario into the same scenario with one fault: it
edits the devices' settings (``Scenario.hal_settings``, as a station config would)
or the simulated person's script, never the code. The seed picks where the fault
strikes (which motion, which frame), so a class over 50 seeds hits 50 moments.

``policy`` says what a safe run looks like (docs/faults.md):

- ``stop``: a hazard latches; the arm is still within 2 ticks of the detection; no
  motion starts until a person resumes;
- ``retry``: no hazard is needed; the tree retries a bounded number of times, asks
  the person or gives the task up, and never collapses a stack.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, Literal

from station.scenarios import Scenario

Policy = Literal["stop", "retry"]


@dataclass(frozen=True, kw_only=True)
class FaultClass:
    """One kind of fault: what it injects, what a safe run proves, where it applies."""

    name: str
    doc: str
    proves: str
    policy: Policy
    #: Scenarios it applies to; the first is its default.
    scenarios: tuple[str, ...]
    inject: Callable[[Scenario, int], Scenario]

    def describe(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "doc": self.doc,
            "proves": self.proves,
            "policy": self.policy,
            "scenarios": list(self.scenarios),
        }


def _hal(sc: Scenario, device: str, **settings: Any) -> Scenario:
    """The scenario with these settings merged into one device's."""
    merged = {k: dict(v) for k, v in sc.hal_settings.items()}
    merged[device] = {**merged.get(device, {}), **settings}
    return replace(sc, hal_settings=merged)


def _cell(sc: Scenario, **changes: Any) -> Scenario:
    """The scenario with these tree settings changed (as a station config would)."""
    return replace(sc, cell=replace(sc.cell, **changes))


def _arm_stops(sc: Scenario, *, after: int, estop: bool) -> Scenario:
    """One injected stop, halfway through the first motion after ``after`` motions."""
    return _hal(
        sc, "arm", protective_stop_after_motions=after, protective_stops=1, stop_is_estop=estop
    )


def _script(sc: Scenario, **changes: Any) -> Scenario:
    return replace(sc, script=replace(sc.script, **changes))


ARM_SCENARIOS = ("extract", "clear", "assist")

FAULTS: dict[str, FaultClass] = {
    f.name: f
    for f in (
        FaultClass(
            name="protective_stop",
            doc="the arm's controller stops it halfway through a motion (once), as its "
            "collision or limit monitoring does",
            proves="the fault latches, nothing moves until a person resumes, the task "
            "then finishes or is given up without a collapse",
            policy="stop",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _arm_stops(sc, after=2 + seed % 4, estop=False),
        ),
        FaultClass(
            name="emergency_stop",
            doc="the cell's emergency-stop button is pressed while the arm moves "
            "(reported by the arm's controller)",
            proves="as protective_stop: stopped, held, resumed only by a person",
            policy="stop",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _arm_stops(sc, after=1 + seed % 5, estop=True),
        ),
        FaultClass(
            name="arm_command_timeout",
            doc="a linear move command gets no answer in time (the arm may have started)",
            proves="the arm is stopped and held: an unknown motion is not retried by itself",
            policy="stop",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(
                sc, "arm", faults={"timeout_on": {"move_linear": 1 + seed % 3}}
            ),
        ),
        FaultClass(
            name="vacuum_lost_carrying",
            doc="the suction cup loses its vacuum half a second into a grip (one grip)",
            proves="the loss latches and the arm stops; the dropped box is the fault's, "
            "nothing the robot does afterwards collapses another",
            policy="stop",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(
                sc, "suction", vacuum_loss_after_s=0.5, vacuum_loss_on_grip=1 + seed % 2
            ),
        ),
        FaultClass(
            name="camera_frozen",
            doc="the camera keeps sending its last frame (a hung driver)",
            proves="stale frames latch a fault and stop motion; nothing moves on old data",
            policy="stop",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(sc, "camera", freeze_after_frames=6 + seed % 20),
        ),
        FaultClass(
            name="camera_drop_burst",
            doc="five camera frames in a row are dropped",
            proves="a short gap is ridden out or retried; no unsafe motion, no collapse",
            policy="retry",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(
                sc, "camera", drop_burst_after=2 + seed % 10, drop_burst_frames=5
            ),
        ),
        FaultClass(
            name="depth_holes",
            doc="10-30 % of the depth pixels come back empty (NaN), scattered: a dusty "
            "lens, a glossy box, sunlight",
            proves="the scene is still measured or the look fails cleanly; nothing moves on "
            "a box measured wrong, no collapse",
            policy="retry",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(
                sc, "camera", noise={"hole_fraction": 0.1 + 0.05 * (seed % 5)}
            ),
        ),
        FaultClass(
            name="camera_bumped",
            doc="the camera is knocked 4-7 cm after 15-27 frames (mid-task); its frames "
            "still carry the old calibration",
            proves="a knocked camera does not make the robot collapse a stack: the shelf "
            "seen to move stops the arm, or the error stays within what the checks tolerate",
            policy="retry",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(
                sc,
                "camera",
                bump_after_frames=15 + seed % 13,
                bump_m=(0.04 + 0.01 * (seed % 4), 0.0, 0.01),
            ),
        ),
        FaultClass(
            name="arm_link_lost",
            doc="the link to the arm's controller drops for good after 200-1200 calls "
            "(mid-task, often mid-motion)",
            proves="the lost link latches a fault and nothing moves again; the task is "
            "given up, never resumed on a link that is gone",
            policy="stop",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(
                sc, "arm", faults={"comms_lost_after_calls": 200 + 100 * (seed % 11)}
            ),
        ),
        FaultClass(
            name="grip_not_built",
            doc="the cup builds no vacuum on the first or second grip (a torn cup, a porous box)",
            proves="a grip that holds nothing is noticed before the box is pulled; the step "
            "is retried or the task given up, no collapse",
            policy="retry",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _hal(sc, "suction", no_seal_on=1 + seed % 2),
        ),
        FaultClass(
            name="planner_timeout",
            doc="the planning process does not answer (hung or far too slow)",
            proves="the tree does not wait forever: after plan_timeout_s the planner is "
            "ended and the task given up cleanly, nothing moves",
            policy="retry",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _cell(sc, plan_latency_s=1e4, plan_timeout_s=30.0 + seed % 3),
        ),
        FaultClass(
            name="late_tick",
            doc="the tree's loop stalls once for 0.5 s, 30-230 ticks in (a long garbage "
            "collection, a swapped-out process), while the arm and the world go on",
            proves="a motion the tree does not watch for half a second collapses nothing "
            "and pushes no box: the arm's own goals and checks bound it",
            policy="retry",
            scenarios=ARM_SCENARIOS,
            inject=lambda sc, seed: _cell(sc, stall_after_ticks=30 + 20 * (seed % 11)),
        ),
        FaultClass(
            name="person_wrong_box",
            doc="the person takes another box than the one asked for",
            proves="the robot notices the shelf is not as planned and plans again",
            policy="retry",
            scenarios=("clear",),
            inject=lambda sc, seed: _script(sc, wrong_box=True),
        ),
        FaultClass(
            name="person_never_answers",
            doc="the person never answers the robot's request to share the work",
            proves="the task times out and is given up cleanly: nothing moves, nothing waits "
            "forever",
            policy="retry",
            scenarios=("clear",),
            inject=lambda sc, seed: _script(sc, accept="silent"),
        ),
    )
}


def fault_class(name: str) -> FaultClass:
    """The class called ``name``; ValueError listing the known ones."""
    try:
        return FAULTS[name]
    except KeyError:
        raise ValueError(f"fault class {name!r} is unknown (known: {', '.join(FAULTS)})") from None
