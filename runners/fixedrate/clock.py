"""Clocks for the run loop: simulated (as fast as possible) and wall clock at a fixed rate.

WallClock keeps monotonic deadlines t0 + k T (no drift from accumulated sleeps): it sleeps
until `spin` s before each deadline, then spins, sleeping 20 us at each turn until the last
0.1 ms: another thread of the process that waits for the GIL (a library calling back into
Python from a thread of its own) takes it then, where a bare spin would make it wait for the
interpreter's 5 ms switch interval (a sleep(0) lets go of the GIL, but takes it
back before a thread woken on another CPU can). A tick that starts after its deadline is late
by the difference; a tick whose deadline passed by a whole period or more is missed (its
deadline is skipped, the loop does not try to catch up in a burst), unless the clock is made
with `catch_up` C: then a tick up to C s behind runs at once, back to back with the ticks
behind it, and only further behind are deadlines skipped. A controller must not catch up (a
burst of commands is no control); a simulated plant must (the arm it plays does not slow
when the PC is loaded: its time is the wall's). Lateness samples live in a
fixed-size ring, so a run of any length uses bounded memory; count and max are exact.
"""

from __future__ import annotations

import time

import numpy as np


class SimClock:
    """Simulated time: wait() returns at once; deterministic."""

    realtime = False

    def __init__(self, period: float):
        self.period = period
        self.late = self.missed = 0

    def start(self) -> None:
        pass

    def wait(self) -> None:
        pass

    def report(self) -> dict:
        return {"clock": "simulated"}


YIELD_S = 2e-5  # a spinning wait sleeps this long at each turn, until YIELD_UNTIL_S before the deadline
YIELD_UNTIL_S = 1e-4


class WallClock:
    realtime = True

    def __init__(self, period: float, spin: float = 5e-4, ring: int = 1 << 20, catch_up: float = 0.0):
        self.period = period
        self.spin = spin
        self.behind_limit = max(period, catch_up)  # s behind a deadline at which deadlines are skipped
        self._lateness = np.zeros(ring)
        self._n = 0
        self.max_lateness = 0.0
        self.late = 0  # ticks started after their deadline by more than 10 % of a period
        self.missed = 0  # deadlines skipped

    def start(self, t0: float | None = None) -> None:
        """Deadlines from t0 (time.perf_counter() s; now when None): t0 + T, t0 + 2 T, ..."""
        self.t0 = time.perf_counter() if t0 is None else t0
        self._k = 0
        self.woke = self.t0  # when the last wait returned

    @property
    def deadline(self) -> float:
        """The deadline of the tick last waited for (t0 before the first), skipped ones counted."""
        return self.t0 + self._k * self.period

    def wait(self) -> None:
        """Block until the next deadline; record how late this tick starts."""
        self._k += 1
        period = self.period
        deadline = self.t0 + self._k * period
        now = time.perf_counter()
        if now >= deadline + self.behind_limit:
            skip = int((now - deadline) // period)
            self.missed += skip
            self._k += skip
            deadline += skip * period
        if deadline - now > self.spin:
            time.sleep(deadline - now - self.spin)
        while (now := time.perf_counter()) < deadline:
            if deadline - now > YIELD_UNTIL_S:  # the GIL to a thread that waits for it, for long enough to take it
                time.sleep(YIELD_S)
        self.woke = now
        lateness = now - deadline
        self._lateness[self._n % self._lateness.size] = lateness
        self._n += 1
        if lateness > self.max_lateness:
            self.max_lateness = lateness
        if lateness > 0.1 * period:
            self.late += 1

    def lateness(self) -> np.ndarray:
        """The recorded lateness samples (s), the latest `ring` of them."""
        return self._lateness[: min(self._n, self._lateness.size)]

    def report(self) -> dict:
        lat = self.lateness()
        p50, p99 = (np.percentile(lat, [50, 99]) if lat.size else (0.0, 0.0))
        return {"clock": "wall", "rate_hz": 1.0 / self.period, "ticks": self._n, "late": self.late,
                "missed": self.missed, "lateness_p50_us": p50 * 1e6, "lateness_p99_us": p99 * 1e6,
                "lateness_max_us": self.max_lateness * 1e6}
