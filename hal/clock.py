"""Clocks: real time for the kiosk and hardware, simulated time for fast simulation.

Every device and the simulated world read time from a :class:`Clock`, so a shift
can run faster than real time (``SimClock``) or in step with the wall
(``RealClock``).
"""

from __future__ import annotations

import threading
import time
from typing import Protocol


class Clock(Protocol):
    """A monotonic clock in seconds.

    ``lockstep``: time moves only when the tick loop moves it (a simulation); work
    that takes time (perception, planning, speech) is then given its modelled latency
    on this clock instead of the wall time it took.
    """

    lockstep: bool

    def now(self) -> float: ...

    def sleep(self, dt_s: float) -> None: ...


class RealClock:
    """Wall time (``time.monotonic``) since construction."""

    lockstep = False

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self._t0

    def sleep(self, dt_s: float) -> None:
        if dt_s > 0:
            time.sleep(dt_s)


class SimClock:
    """Simulated time that only moves when told: ``advance()`` or ``sleep()``."""

    lockstep = True

    def __init__(self, start_s: float = 0.0) -> None:
        self._t = start_s
        self._lock = threading.Lock()

    def now(self) -> float:
        with self._lock:
            return self._t

    def advance(self, dt_s: float) -> float:
        if dt_s < 0:
            raise ValueError(f"SimClock cannot go backwards (dt_s={dt_s})")
        with self._lock:
            self._t += dt_s
            return self._t

    def sleep(self, dt_s: float) -> None:
        self.advance(max(0.0, dt_s))
