"""`RetargetThread`: the next tick's retargeting, done on its own thread just before that tick starts.

The sim thread's 60 Hz tick used to retarget (wrist + hand IK, ~1.5-4 ms of Python) and then step the
physics. With this thread the tick only steps: after each tick the sim thread asks for the next tick's plan
(`request(due_monotonic_s)`), this thread wakes at `due - lead_s`, takes the freshest hand frame, retargets
and leaves the result in a one-slot mailbox; the next tick picks it up (`take`). The retargeting runs while
the sim thread sleeps (no GIL contention with it), on the other core when the sim thread is busy, and a
frame is retargeted `lead_s` before the tick that applies it instead of inside that tick: the pose a hand
frame produces reaches the headset about as soon as before (the tick that applies it is shorter).

Only one plan is in flight; a plan that is not ready when the tick starts is waited for up to `wait_s`,
then the tick holds the robot (`late` counts those). Whatever the plan function raises is kept and
re-raised on the sim thread by `take` (the loop decides what to do with it), never lost on this thread.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class RetargetThread(Generic[T]):
    """Runs `plan()` on a thread ahead of each tick; see the module docstring."""

    def __init__(
        self,
        plan: Callable[[], T],
        lead_s: float,
        wait_s: float,
        realtime_priority: int | None = None,
    ):
        self._plan = plan
        self.lead_s = lead_s
        """How long before a tick's start its plan is computed [s]."""
        self.wait_s = wait_s
        """How long a tick waits for a plan still being computed [s]."""
        self.realtime_priority = realtime_priority
        self._cond = threading.Condition()
        self._due_s: float | None = None
        self._result: tuple[T | None, BaseException | None] | None = None
        self._busy = False
        self._stop = False
        self.late = 0
        """Ticks that found no plan ready after `wait_s` (they held the robot)."""
        self.plan_ms: list[float] = []
        """Wall time [ms] of each plan (the last `keep` of them)."""
        self.plan_cpu_ms: list[float] = []
        """This thread's CPU time [ms] per plan."""
        self.keep = 3600
        self._thread = threading.Thread(target=self._run, name="spd-vr-retarget", daemon=True)
        self._thread.start()

    def request(self, due_monotonic_s: float) -> None:
        """Ask for the plan of the tick that starts at `due_monotonic_s` (`time.monotonic()` clock)."""
        with self._cond:
            self._due_s = due_monotonic_s
            self._cond.notify_all()

    def take(self) -> tuple[bool, T | None]:
        """(ready, plan) for the tick starting now: the plan computed for it (waiting up to `wait_s` while one
        is being computed), or (False, None). Re-raises what the plan function raised."""
        with self._cond:
            if self._result is None and (self._busy or self._due_s is not None):
                self._cond.wait_for(lambda: self._result is not None or self._stop, timeout=self.wait_s)
            result, self._result = self._result, None
        if result is None:
            self.late += 1
            return False, None
        value, error = result
        if error is not None:
            raise error
        return True, value

    def discard(self) -> None:
        """Drop a plan computed but not taken (e.g. made before a reset of what it was planned from)."""
        with self._cond:
            self._result = None

    def stop(self) -> None:
        with self._cond:
            self._stop = True
            self._cond.notify_all()
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        if self.realtime_priority is not None:
            from spd_vr._sim_loop import _set_realtime

            _set_realtime(self.realtime_priority)
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._stop or self._due_s is not None)
                if self._stop:
                    return
                due = self._due_s
                # Sleep until `lead_s` before the tick (woken early only to stop).
                while not self._stop and (delay := due - self.lead_s - time.monotonic()) > 0:
                    self._cond.wait(delay)
                if self._stop:
                    return
                self._due_s = None
                self._busy = True
            t0, c0 = time.perf_counter(), time.thread_time()
            try:
                result: tuple[T | None, BaseException | None] = (self._plan(), None)
            except BaseException as e:  # handed to the sim thread by `take`
                result = (None, e)
            wall_ms, cpu_ms = 1e3 * (time.perf_counter() - t0), 1e3 * (time.thread_time() - c0)
            with self._cond:
                self._result = result
                self._busy = False
                self.plan_ms.append(wall_ms)
                self.plan_cpu_ms.append(cpu_ms)
                if len(self.plan_ms) > 2 * self.keep:
                    del self.plan_ms[: self.keep], self.plan_cpu_ms[: self.keep]
                self._cond.notify_all()
