"""The suction cup on the Doosan arm: a valve on a digital output, a vacuum switch on an input.

Both are wired to the arm's controller, so :class:`DoosanSuction` speaks through the
arm's link (``suction on|off``; the switch is in every state reply). ``holding`` is
the vacuum switch. The switch opening while the valve is on and a box was held
latches VacuumLost. The cup cannot tell which box it holds (``held_box`` is None).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from hal.clock import Clock
from hal.doosan.arm import DoosanArm
from hal.errors import CommsLost, ConfigError, VacuumLost
from hal.faults import FaultConfig
from hal.interfaces import Arm, FaultLatch, Suction
from hal.types import SuctionState


@dataclass(frozen=True, kw_only=True)
class DoosanSuctionConfig:
    """The cup; its wiring is in the arm's config (valve_do, vacuum_di)."""

    faults: FaultConfig = field(default_factory=FaultConfig)


class DoosanSuction(Suction):
    """The vacuum cup at a :class:`DoosanArm`'s TCP."""

    needs = ("arm", "clock")

    def __init__(self, config: DoosanSuctionConfig, arm: Arm, clock: Clock) -> None:
        if not isinstance(arm, DoosanArm):
            raise ConfigError(
                f"the Doosan suction cup needs the Doosan arm, not {type(arm).__name__}"
            )
        super().__init__(config.faults)
        self.config = config
        self.arm = arm
        self.clock = clock
        self._latch = FaultLatch()
        self._was_holding = False

    def _on_configure(self) -> None:
        self.arm.connected_link()  # the arm's controller link must be up
        self._latch.clear()
        self._was_holding = False

    def _on_shutdown(self) -> None:
        pass  # the valve stays as it is: the program keeps a carried box on the cup

    def state(self) -> SuctionState:
        with self._lock:
            self._require_configured("state")
            valve, holding = self._observe()
            return SuctionState(
                t_s=self.clock.now(),
                vacuum_on=valve,
                holding=holding,
                held_box=None,
                fault=self._latch.name,
            )

    def on(self) -> None:
        with self._lock:
            self._require_active("on")
            self._observe()
            self._latch.check()
            self._request("on")

    def release(self) -> None:
        with self._lock:
            self._require_active("release")
            self._request("off")
            self._was_holding = False

    def check(self) -> None:
        with self._lock:
            self._require_configured("check")
            self._observe()
            self._latch.check()

    def reset_fault(self) -> None:
        with self._lock:
            self._latch.clear()

    def _request(self, word: str) -> None:
        try:
            self.arm.connected_link().request("suction", word)
        except CommsLost as e:
            self._latch.set(e)
            raise

    def _observe(self) -> tuple[bool, bool]:
        """(valve open, vacuum switch closed); latches a lost grip or link."""
        c = self.arm.config
        try:
            st = self.arm.connected_link().latest()
        except CommsLost as e:
            self._latch.set(e)
            raise
        valve, holding = st.output_on(c.valve_do), st.input_on(c.vacuum_di)
        if valve and self._was_holding and not holding:
            self._latch.set(VacuumLost("suction: the vacuum switch opened while carrying"))
        self._was_holding = valve and holding and self._latch.error is None
        return valve, holding and self._latch.error is None
