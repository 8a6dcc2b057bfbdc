"""The device lifecycle every HAL device follows (ros2_control style).

States and transitions::

    UNCONFIGURED --configure()--> INACTIVE --activate()--> ACTIVE
         ^                          |   ^                    |
         +-------cleanup()----------+   +---deactivate()-----+
    any state --shutdown()--> FINALIZED

``__init__`` stores config and touches no hardware. ``configure()`` opens comms
(state readable, commands refused), ``activate()`` enables commands. A failed
``configure()`` leaves the device UNCONFIGURED and reusable. Used as a context
manager a device is configured and activated on entry and shut down on exit.
"""

from __future__ import annotations

import contextlib
import enum
import threading
from collections.abc import Callable
from typing import ClassVar, Self

from hal.errors import LifecycleError, NotActiveError, NotConfiguredError
from hal.faults import FaultConfig, FaultInjector


class State(enum.Enum):
    UNCONFIGURED = "unconfigured"
    INACTIVE = "inactive"
    ACTIVE = "active"
    FINALIZED = "finalized"


class Device:
    """Base class: lifecycle transitions, state guards and fault injection.

    Backends override the ``_on_*`` hooks; the public transitions handle state,
    locking and injected faults.
    """

    name = "device"
    #: What the factory hands the constructor after the config, by keyword:
    #: ``runtime`` (the shared simulated world), ``arm`` (the arm device, built first:
    #: a real vacuum is a digital output of the arm's controller), ``clock``.
    needs: ClassVar[tuple[str, ...]] = ()
    #: A simulated backend (runs on the simulated world and may run on a SimClock);
    #: a rig with any other device runs on the wall clock.
    simulated: ClassVar[bool] = False

    def __init__(self, faults: FaultConfig | None = None) -> None:
        self._state = State.UNCONFIGURED
        self._lock = threading.RLock()
        self._faults = FaultInjector(faults or FaultConfig(), self.name)

    @property
    def lifecycle(self) -> State:
        """The lifecycle state (``state()`` on a device is its sensor state)."""
        return self._state

    # --- transitions -------------------------------------------------------
    def configure(self) -> None:
        with self._lock:
            self._expect(State.UNCONFIGURED, "configure")
            try:
                self._faults.check("configure")
                self._on_configure()
            except BaseException:
                self._safe_cleanup()
                raise
            self._state = State.INACTIVE

    def activate(self) -> None:
        with self._lock:
            self._expect(State.INACTIVE, "activate")
            self._faults.check("activate")
            self._on_activate()
            self._state = State.ACTIVE

    def deactivate(self) -> None:
        with self._lock:
            self._expect(State.ACTIVE, "deactivate")
            self._state = State.INACTIVE
            self._faults.check("deactivate")
            self._on_deactivate()

    def cleanup(self) -> None:
        with self._lock:
            self._expect(State.INACTIVE, "cleanup")
            self._state = State.UNCONFIGURED
            self._faults.reset_link()
            self._on_cleanup()

    def shutdown(self) -> None:
        """Leave any state for FINALIZED; never raises for state.

        Every step runs even when an earlier one raises (a deactivate that fails
        still closes comms and releases the device); the device is FINALIZED at the
        end, and the first error is raised then.
        """
        with self._lock:
            if self._state is State.FINALIZED:
                return
            was = self._state
            self._state = State.FINALIZED
            steps: list[tuple[str | None, Callable[[], None]]] = []
            if was is State.ACTIVE:
                steps.append(("deactivate", self._on_deactivate))
            if was in (State.ACTIVE, State.INACTIVE):
                steps.append((None, self._on_cleanup))
            steps.append(("shutdown", self._on_shutdown))
            first: Exception | None = None
            for injectable, step in steps:
                try:
                    if injectable is not None:
                        self._faults.check(injectable)
                    step()
                except Exception as e:  # noqa: BLE001 - every step runs; the first error is raised below
                    first = first or e
            if first is not None:
                raise first

    def __enter__(self) -> Self:
        self.configure()
        try:
            self.activate()
        except BaseException:
            self.shutdown()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    # --- guards --------------------------------------------------------------
    def _expect(self, state: State, action: str) -> None:
        if self._state is not state:
            raise LifecycleError(
                f"{self.name}: cannot {action} while {self._state.value} (needs {state.value})"
            )

    def _require_configured(self, method: str) -> None:
        """Guard for reads: configured (inactive or active), and the fault check."""
        if self._state not in (State.INACTIVE, State.ACTIVE):
            raise NotConfiguredError(
                f"{self.name}: {method} needs configure() first ({self._state.value})"
            )
        self._faults.check(method)

    def _require_active(self, method: str) -> None:
        """Guard for commands: active, and the fault check."""
        if self._state is not State.ACTIVE:
            if self._state is State.INACTIVE:
                raise NotActiveError(
                    f"{self.name}: {method} refused while inactive; activate() first"
                )
            raise NotConfiguredError(
                f"{self.name}: {method} needs configure() first ({self._state.value})"
            )
        self._faults.check(method)

    def _safe_cleanup(self) -> None:
        # The configure error is the one to report; cleanup of a half-open device
        # may fail too and must not mask it.
        with contextlib.suppress(Exception):
            self._on_cleanup()

    # --- hooks -----------------------------------------------------------------
    def _on_configure(self) -> None:
        """Open comms. Raise to fail; partial work is undone by _on_cleanup."""

    def _on_activate(self) -> None:
        """Enable commands."""

    def _on_deactivate(self) -> None:
        """Stop motion and disable commands."""

    def _on_cleanup(self) -> None:
        """Close comms. Must tolerate a partially configured device."""

    def _on_shutdown(self) -> None:
        """Release everything for good."""
