"""`RetargetThread`: one plan per request, computed `lead_s` before its tick, errors handed to the caller."""

from __future__ import annotations

import threading
import time

import pytest

from spd_vr._retarget_thread import RetargetThread


def test_a_requested_plan_is_computed_once_before_its_due_time_and_taken_once():
    started: list[float] = []

    def plan() -> int:
        started.append(time.monotonic())
        return len(started)

    worker = RetargetThread(plan, lead_s=0.02, wait_s=5.0)
    try:
        due = time.monotonic() + 0.1
        worker.request(due)
        assert worker.take() == (True, 1)  # waits for the plan in flight
        assert started[0] >= due - 0.02  # not computed earlier than `lead_s` before its tick
        assert worker.take() == (False, None)  # nothing requested: no plan, no wait
        assert worker.late == 1 and len(started) == 1
    finally:
        worker.stop()


def test_a_tick_takes_the_plan_of_the_latest_request_in_order():
    calls = iter(range(100))
    worker = RetargetThread(lambda: next(calls), lead_s=0.0, wait_s=5.0)
    try:
        got = []
        for _ in range(20):
            worker.request(time.monotonic())
            got.append(worker.take()[1])
        assert got == list(range(20))
    finally:
        worker.stop()


def test_what_a_plan_raises_reaches_the_taker_and_the_thread_goes_on():
    n = {"calls": 0}

    def plan() -> str:
        n["calls"] += 1
        if n["calls"] == 1:
            raise RuntimeError("retarget bug")
        return "ok"

    worker = RetargetThread(plan, lead_s=0.0, wait_s=5.0)
    try:
        worker.request(time.monotonic())
        with pytest.raises(RuntimeError, match="retarget bug"):
            worker.take()
        worker.request(time.monotonic())
        assert worker.take() == (True, "ok")
    finally:
        worker.stop()


def test_a_plan_not_ready_within_the_wait_is_late_and_arrives_for_the_next_tick():
    release = threading.Event()

    def plan() -> str:
        release.wait(5.0)
        return "slow"

    worker = RetargetThread(plan, lead_s=0.0, wait_s=0.01)
    try:
        worker.request(time.monotonic())
        assert worker.take() == (False, None) and worker.late == 1
        release.set()
        worker._thread.join(0.0)
        deadline = time.monotonic() + 5.0
        while worker._busy and time.monotonic() < deadline:
            time.sleep(0.001)
        assert worker.take() == (True, "slow")
    finally:
        worker.stop()


def test_stop_ends_the_thread_while_it_waits_for_a_far_due_time():
    worker = RetargetThread(lambda: None, lead_s=0.0, wait_s=1.0)
    worker.request(time.monotonic() + 3600.0)
    worker.stop()
    assert not worker._thread.is_alive()
