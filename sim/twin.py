"""The twin: a PyBullet world built from a scene (the robot's belief), settled and saved.

The twin is built from what perception saw (or a scene file), never from the
ground truth. Building it repairs small inconsistencies (:mod:`core.repair`),
settles it, and refuses scenes whose boxes fall by themselves. Its settled
state is saved once, so each "what if" (remove a box, pull it out, hold a
neighbour) starts from the same state and costs only the steps it needs.

Errors::

    ValueError
    └── SceneError
        └── UnstableSceneError      boxes that fall by themselves (no plan possible)
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pybullet

from core.repair import Repair, repair_scene
from core.scene import Scene, SceneError
from sim.world import PhysicsConfig, ShelfWorld

#: A box has started to move once it is this far from its rest pose.
ONSET_M = 0.002
#: Far away and out of every contact: where a removed box waits until the state is restored.
_PARK_M = (100.0, 0.0, 0.0)


class UnstableSceneError(SceneError):
    """The scene's boxes do not stand by themselves; the message names them."""


@dataclass(frozen=True, kw_only=True)
class TwinConfig:
    """How the twin is built and how its simulations decide."""

    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    snap_m: float = 0.03
    push_m: float = 0.02
    settle_max_s: float = 2.0
    unstable_m: float = 0.03
    moved_speed_tol_mps: float = 0.05
    settle_band_m: float = 0.001
    #: The window over which no box may newly move and unmoved boxes must stay within
    #: ``settle_band_m``: 9 checks of 6 steps (before session 5 it was called 0.25 s and
    #: was this long: 10 samples span 9 intervals).
    calm_s: float = 0.225
    #: A shorter, much stricter window that also decides: every unmoved box varied by
    #: less than ``quiet_band_m`` over ``quiet_s`` (a tip starting from rest shows
    #: sooner as a small band in a short window than as a big one in a long window).
    quiet_s: float = 0.075
    quiet_band_m: float = 5e-5
    check_every_steps: int = 6

    def __post_init__(self) -> None:
        for name in (
            "snap_m",
            "push_m",
            "settle_max_s",
            "unstable_m",
            "moved_speed_tol_mps",
            "settle_band_m",
            "calm_s",
            "quiet_s",
            "quiet_band_m",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"TwinConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.check_every_steps < 1:
            raise ValueError("TwinConfig.check_every_steps must be >= 1")
        if not self.quiet_s < self.calm_s:
            raise ValueError("TwinConfig.quiet_s must be shorter than calm_s")


@dataclass(frozen=True)
class Outcome:
    """What a simulated intervention did: final displacement of every other box (m)."""

    displacement_m: dict[int, float]
    sim_s: float
    steps: int
    #: When each box first moved more than ONSET_M, seconds after the intervention.
    onset_s: dict[int, float] = field(default_factory=dict)

    def moved(self, threshold_m: float) -> list[int]:
        return sorted(i for i, d in self.displacement_m.items() if d > threshold_m)

    def total_m(self) -> float:
        return float(sum(self.displacement_m.values()))


class Twin:
    """A settled PyBullet copy of a scene, with its state saved for repeated what-ifs."""

    def __init__(self, scene: Scene, config: TwinConfig | None = None) -> None:
        self.config = config or TwinConfig()
        self.scene, self.repairs = repair_scene(
            scene, snap_m=self.config.snap_m, push_m=self.config.push_m
        )
        self.world = ShelfWorld.from_scene(self.scene, self.config.physics)
        self.settle_s = self.world.settle(max_s=self.config.settle_max_s)
        self._check_settled()
        self._save()

    @classmethod
    def from_world(cls, world: ShelfWorld, config: TwinConfig | None = None) -> Twin:
        """A twin of a world built by hand (e.g. with a leaning box, which a scene cannot hold).

        The world is settled as it is; no repair, no stability check.
        """
        twin = cls.__new__(cls)
        twin.config = config or TwinConfig()
        twin.world, twin.repairs = world, []
        twin.scene = Scene(
            shelf=world.shelf, boxes=tuple(world.box_spec(i) for i in world.box_ids())
        )
        twin.settle_s = world.settle(max_s=twin.config.settle_max_s)
        twin._save()
        return twin

    def _save(self) -> None:
        # Settled means at rest: what is left of the settling (a few mm/s of jitter)
        # is not carried into every what-if, where it would look like a creep.
        for i in self.world.box_ids():
            self.world.client.resetBaseVelocity(self.world.body_of(i), (0, 0, 0), (0, 0, 0))
        self.rest = {i: np.asarray(self.world.pose(i).position_m) for i in self.world.box_ids()}
        self._state = self.world.client.saveState()
        self.contacts = self.box_contacts()

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> Twin:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _check_settled(self) -> None:
        fell = []
        for box in self.scene.boxes:
            moved = math.dist(self.world.pose(box.id).position_m, box.position)
            if moved > self.config.unstable_m:
                fell.append(f"box {box.id} moved {moved * 100:.0f} cm")
            elif moved > 0.002:
                self.repairs.append(
                    Repair(
                        box.id,
                        "settle",
                        (0.0, 0.0, 0.0),
                        f"settled {moved * 1000:.1f} mm in physics",
                    )
                )
        if fell:
            raise UnstableSceneError(
                "the scene is not stable, boxes fall by themselves: " + "; ".join(fell)
            )

    # --- what-ifs --------------------------------------------------------------------
    def restore(self) -> None:
        """Back to the settled state, every box asleep (it was at rest)."""
        c = self.world.client
        c.restoreState(stateId=self._state)
        for box_id in self.world.box_ids():
            body = self.world.body_of(box_id)
            # A sleeping body's collider is not moved by restoreState: reset it explicitly,
            # or the next what-if collides with where the box was in the last one.
            pos, quat = c.getBasePositionAndOrientation(body)
            c.resetBasePositionAndOrientation(body, pos, quat)
            c.changeDynamics(body, -1, activationState=pybullet.ACTIVATION_STATE_SLEEP)

    def box_contacts(self) -> dict[int, set[int]]:
        """Box id -> ids of the boxes it touches in the settled state."""
        self.restore()
        self.world.client.performCollisionDetection()
        body_to_box = self.world.box_of_body()
        out: dict[int, set[int]] = {i: set() for i in self.world.box_ids()}
        for box_id in self.world.box_ids():
            for c in self.world.client.getContactPoints(bodyA=self.world.body_of(box_id)):
                other = body_to_box.get(c[2])
                if other is not None and c[8] < 0.002:
                    out[box_id].add(other)
        return out

    def remove(
        self,
        box_id: int,
        *,
        max_s: float,
        threshold_m: float = 0.01,
        full_length: bool = False,
        hold: int | None = None,
    ) -> Outcome:
        """What if the box vanished (the paper's removal)? Optionally a hand holds ``hold``."""
        self.restore()
        return self._intervene(
            box_id,
            extract=False,
            max_s=max_s,
            threshold_m=threshold_m,
            full_length=full_length,
            hold=hold,
        )

    def extract(
        self,
        box_id: int,
        *,
        max_s: float,
        threshold_m: float = 0.01,
        hold: int | None = None,
        speed_mps: float = 0.25,
        grip_force_n: float = 300.0,
    ) -> Outcome:
        """What if the box were pulled straight out toward the front, as the robot does?"""
        self.restore()
        return self._intervene(
            box_id,
            extract=True,
            max_s=max_s,
            threshold_m=threshold_m,
            hold=hold,
            speed_mps=speed_mps,
            grip_force_n=grip_force_n,
        )

    def extract_holding(
        self,
        box_id: int,
        hold: int,
        *,
        max_s: float,
        threshold_m: float = 0.01,
        speed_mps: float = 0.25,
        grip_force_n: float = 300.0,
        hold_force_n: float = 150.0,
    ) -> tuple[Outcome, Outcome]:
        """Pull ``box_id`` out while ``hold`` is held, then let go.

        Returns the outcomes during the pull and after the hold is released; the
        second one's displacements are from the start, and include the held box.
        """
        self.restore()
        during = self._intervene(
            box_id,
            extract=True,
            max_s=max_s,
            threshold_m=threshold_m,
            hold=hold,
            speed_mps=speed_mps,
            grip_force_n=grip_force_n,
            hold_force_n=hold_force_n,
        )
        self.world.wake(self.world.box_ids())
        after = self._run({box_id}, max_s, False, threshold_m)
        return during, after

    def remove_for_good(self, box_id: int, *, duration_s: float) -> Outcome:
        """The paper's removal: delete the body and simulate a fixed ``duration_s``.

        The twin cannot be restored afterwards (one twin per removal, as in the paper).
        """
        self.restore()
        self.world.remove_box(box_id)
        return self._run({box_id}, duration_s, True, 0.0)

    def execute(
        self,
        box_id: int,
        *,
        extract: bool,
        max_s: float,
        threshold_m: float = 0.01,
        hold: int | None = None,
    ) -> Outcome:
        """Take the box away for real, from the current state (to execute a sequence).

        Displacements are measured from where the boxes were just before. ``hold``: a
        box held where it is meanwhile (pinned again at each call, where the last one
        left it: a hold kept over several removals).
        """
        self.rest = {i: np.asarray(self.world.pose(i).position_m) for i in self.world.box_ids()}
        return self._intervene(
            box_id, extract=extract, max_s=max_s, threshold_m=threshold_m, delete=True, hold=hold
        )

    def _intervene(
        self,
        box_id: int,
        *,
        extract: bool,
        max_s: float,
        threshold_m: float,
        full_length: bool = False,
        hold: int | None = None,
        speed_mps: float = 0.25,
        grip_force_n: float = 300.0,
        hold_force_n: float = 150.0,
        delete: bool = False,
    ) -> Outcome:
        c = self.world.client
        held = self.world.pin(hold, hold_force_n) if hold is not None else None
        pull_s, pull_steps = 0.0, 0
        try:
            if extract:
                pull_s, pull_steps = self._pull(box_id, speed_mps, grip_force_n)
            if delete:
                self.world.remove_box(box_id)
                self.rest.pop(box_id, None)
            else:
                self._park(box_id)
            out = self._run(
                {box_id} | ({hold} if hold is not None else set()), max_s, full_length, threshold_m
            )
        finally:
            if held is not None:
                c.removeConstraint(held)
        return Outcome(out.displacement_m, out.sim_s + pull_s, out.steps + pull_steps, out.onset_s)

    def _pull(self, box_id: int, speed_mps: float, grip_force_n: float) -> tuple[float, int]:
        """Pull the box out toward the front by its depth plus 5 cm; returns (seconds, steps)."""
        c = self.world.client
        pose = self.world.pose(box_id)
        start = np.asarray(pose.position_m)
        cid = self.world.pin(box_id, grip_force_n)
        dt = self.world.physics.time_step_s
        pull_m = self.world.box_spec(box_id).size[1] + 0.05
        steps = math.ceil(pull_m / speed_mps / dt)
        for k in range(1, steps + 1):
            target = start - np.array([0.0, min(pull_m, speed_mps * k * dt), 0.0])
            c.changeConstraint(
                cid,
                jointChildPivot=target.tolist(),
                jointChildFrameOrientation=pose.quat_xyzw,
                maxForce=grip_force_n,
            )
            self.world.step()
        c.removeConstraint(cid)
        return steps * dt, steps

    def _park(self, box_id: int) -> None:
        body = self.world.body_of(box_id)
        park = (_PARK_M[0] + 3.0 * box_id, _PARK_M[1], _PARK_M[2])
        self.world.client.resetBasePositionAndOrientation(body, park, (0, 0, 0, 1))
        self.world.client.resetBaseVelocity(body, (0, 0, 0), (0, 0, 0))
        # Its neighbours wake; their stacks wake through contact, the rest sleeps on.
        self.world.wake(sorted(self.contacts[box_id]))

    def _run(
        self, excluded: set[int], max_s: float, full_length: bool, threshold_m: float
    ) -> Outcome:
        """Step until the outcome is decided (or ``max_s``; always ``max_s`` when full length).

        Decided, checked every few steps: for ``calm_s`` no box newly moved past
        ``threshold_m``; every box that has not moved stayed put over that window (its
        displacement varied by less than ``settle_band_m``, and at that rate it would
        not reach the threshold by ``max_s``: a wobble is allowed, a creep or a tip is
        not, and a box knocked a few millimetres that has come to rest is decided);
        and every box that has moved is slow (``moved_speed_tol_mps``), fell off the
        shelf, or is clear of every unmoved box by more than it can travel before the
        next check. The same holds for the short ``quiet_s`` window with its much
        smaller ``quiet_band_m``, whichever is met first.
        """
        cfg, world = self.config, self.world
        dt = world.physics.time_step_s
        others = [i for i in world.box_ids() if i not in excluded]
        max_steps = max(1, round(max_s / dt))
        # n checks span n - 1 intervals: a window of w seconds needs w / check + 1 samples.
        window = 1 + max(1, round(cfg.calm_s / (cfg.check_every_steps * dt)))
        history: dict[int, deque[float]] = {i: deque(maxlen=window) for i in others}
        steps, last_new_s = 0, 0.0
        moved: set[int] = set()
        onset: dict[int, float] = {}
        disp: dict[int, float] = {}
        while steps < max_steps:
            n = min(cfg.check_every_steps, max_steps - steps)
            world.step(n)
            steps += n
            disp = {i: self._displacement(i) for i in others}  # once per check
            _onsets(disp, onset, steps * dt)
            if full_length:
                continue
            left_s = (max_steps - steps) * dt
            calm_for, now_moved = self._calm_for(disp, threshold_m, n * dt, history, left_s)
            if not now_moved <= moved:
                moved |= now_moved
                last_new_s = steps * dt
            if calm_for is not None and steps * dt - last_new_s >= calm_for:
                break
        return Outcome(disp, steps * dt, steps, onset)

    def _displacement(self, box_id: int) -> float:
        pos, _ = self.world.client.getBasePositionAndOrientation(self.world.body_of(box_id))
        return float(np.linalg.norm(np.asarray(pos) - self.rest[box_id]))

    def _calm_for(
        self,
        displacement_m: dict[int, float],
        threshold_m: float,
        check_dt_s: float,
        history: dict[int, deque[float]],
        left_s: float,
    ) -> tuple[float | None, set[int]]:
        """How long no box may newly move for the outcome to be decided (None: not yet).

        Also returns the boxes that have moved past the threshold.
        """
        c, cfg = self.world.client, self.config
        moved: set[int] = set()
        moving: dict[int, float] = {}
        unmoved: list[int] = []
        # (seconds, band, samples): n checks span n - 1 intervals.
        windows = [
            (w, band, 1 + round(w / check_dt_s))
            for w, band in ((cfg.calm_s, cfg.settle_band_m), (cfg.quiet_s, cfg.quiet_band_m))
        ]
        still = {w: True for w, _, _ in windows}
        for i, disp in displacement_m.items():
            body = self.world.body_of(i)
            h = history[i]
            h.append(disp)
            if disp > threshold_m:
                moved.add(i)
                lin, ang = c.getBaseVelocity(body)
                speed = max(math.hypot(*lin), 0.1 * math.hypot(*ang))
                fell_off = (
                    c.getBasePositionAndOrientation(body)[0][2] < 0.0
                )  # below the lowest board
                if speed > cfg.moved_speed_tol_mps and not fell_off:
                    moving[i] = speed
                continue
            unmoved.append(i)
            for w, band_m, n in windows:
                still[w] = still[w] and _still(h, n, band_m, threshold_m, left_s / w)
        calm_for = min((w for w, ok in still.items() if ok), default=None)
        if calm_for is None or not moving:
            return calm_for, moved
        boxes = {i: c.getAABB(self.world.body_of(i)) for i in [*moving, *unmoved]}
        for i, speed in moving.items():
            reach = 0.02 + speed * 2 * check_dt_s
            for j in unmoved:
                if _aabb_gap(boxes[i], boxes[j]) < reach:
                    return None, moved
        return calm_for, moved


def _onsets(displacement_m: dict[int, float], onset: dict[int, float], t_s: float) -> None:
    """Note when each box first moved more than ONSET_M."""
    for i, d in displacement_m.items():
        if i not in onset and d > ONSET_M:
            onset[i] = t_s


def _still(h: deque[float], n: int, band_m: float, threshold_m: float, left: float) -> bool:
    """Over its last ``n`` checks (one window) the box's displacement varied by less than
    ``band_m`` and, at that rate for the ``left`` windows still to come, stays below the
    threshold."""
    if len(h) < n:
        return False
    recent = list(h)[-n:]
    band = max(recent) - min(recent)
    return band <= band_m and recent[-1] + band * left < threshold_m


def _aabb_gap(
    a: tuple[tuple[float, ...], tuple[float, ...]], b: tuple[tuple[float, ...], tuple[float, ...]]
) -> float:
    """Largest separation of two axis-aligned boxes along any axis (< 0: they overlap)."""
    return max(max(b[0][k] - a[1][k], a[0][k] - b[1][k]) for k in range(3))
