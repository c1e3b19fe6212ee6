"""The running sim loop's threads (issue 18): retargeting on its own thread ahead of each tick, the episode
writer thread, stopping. What a running loop applies and records is what ticking it inline gives."""

from __future__ import annotations

import time

import numpy as np

from spd_data import read_sim_episode
from spd_retarget import SyntheticOperator
from spd_vr import Collection, CollectionConfig, SimLoop
from spd_vr._hand_stream import synthetic_message
from spd_vr._retarget_thread import RetargetThread
from spd_vr._sim_loop import SimLoopConfig

N_TICKS = 45
HOLD_INPUTS = dict(hand_timeout_s=30.0, source_release_s=30.0)
"""Frames stay fresh however slowly a loaded machine ticks: the test is about order, not time."""


class _FrameFeeder:
    """Observer: after tick k submits frame k + 1 (so tick k + 1's plan, inline or on the retarget thread,
    sees exactly that frame) and keeps what each tick applied."""

    def __init__(self, sim: SimLoop):
        self.operator = SyntheticOperator()
        self.commands: list[np.ndarray] = []
        self.seqs: list[int] = []
        sim.submit_hands(synthetic_message(self.operator, 1, 0.0))

    def __call__(self, sim: SimLoop) -> None:
        self.commands.append(sim.last_command.copy())
        self.seqs.append(sim.hand_seq_applied)
        k = sim.tick_count + 1
        sim.submit_hands(synthetic_message(self.operator, k, k / 60.0))


def _loop(retargeter, out_dir=None, **config) -> SimLoop:
    collection = Collection(CollectionConfig(scene="spelling_blocks", out_dir=out_dir, seed=3))
    return SimLoop(collection, retargeter, SimLoopConfig(**HOLD_INPUTS, **config))


def _run_until(sim: SimLoop, n_ticks: int, timeout_s: float = 120.0) -> None:
    sim.start()
    deadline = time.monotonic() + timeout_s
    while sim.tick_count < n_ticks and time.monotonic() < deadline:
        time.sleep(0.01)


def test_the_retarget_thread_applies_the_inline_loops_commands_in_order_and_records_every_row(
    retargeter, tmp_path
):
    inline = _loop(retargeter)
    feed_inline = _FrameFeeder(inline)
    inline.observers.append(feed_inline)
    for _ in range(N_TICKS):
        inline.tick()
    inline.stop()

    # retarget_wait_s: a tick waits for its plan however loaded the machine is (no held ticks)
    threaded = _loop(retargeter, out_dir=tmp_path, retarget_wait_s=30.0)
    feed = _FrameFeeder(threaded)
    threaded.observers.append(feed)
    _run_until(threaded, N_TICKS)
    path = threaded.collection.last_path
    threaded.stop()  # closes the episode (incomplete: no pedal `done`)

    assert threaded.retarget_thread is not None and threaded.retarget_thread.late == 0
    assert feed.seqs[:N_TICKS] == feed_inline.seqs == list(range(1, N_TICKS + 1))
    np.testing.assert_array_equal(np.array(feed.commands[:N_TICKS]), np.array(feed_inline.commands))
    episode = read_sim_episode(path, allow_incomplete=True)
    assert episode.n_ticks == threaded.tick_count  # no row lost between the sim and the writer thread
    assert np.all(np.diff(episode.t_ns) > 0)  # in tick order
    np.testing.assert_array_equal(episode.command, np.array(feed.commands[: episode.n_ticks]))


class _FlakyRetargeter:
    """Raises on every third engaged frame (a retargeting bug); otherwise the real one."""

    def __init__(self, inner):
        self.inner = inner
        self.engaged_calls = 0

    def reset(self, q_rad):
        self.inner.reset(q_rad)

    def tick(self, inputs, clutch_engaged):
        if clutch_engaged:
            self.engaged_calls += 1
            if self.engaged_calls % 3 == 0:
                raise RuntimeError("retargeting bug")
        return self.inner.tick(inputs, clutch_engaged)


def test_a_retargeting_error_holds_the_robot_and_the_running_loop_goes_on(retargeter):
    flaky = _FlakyRetargeter(retargeter)
    sim = _loop(flaky, retarget_wait_s=30.0)
    feed = _FrameFeeder(sim)
    sim.observers.append(feed)
    _run_until(sim, 30)
    alive = sim._thread.is_alive()
    sim.stop(close_episode=False)
    assert alive and sim.tick_count >= 30 and sim.retarget_errors >= 5
    # A failed frame is not applied: the seq does not advance and the targets hold.
    held = [k for k in range(1, 30) if feed.seqs[k] == feed.seqs[k - 1]]
    assert held and all(np.array_equal(feed.commands[k], feed.commands[k - 1]) for k in held)


def test_stop_ends_the_sim_and_retarget_threads_and_closes_a_readable_episode(retargeter, tmp_path):
    sim = _loop(retargeter, out_dir=tmp_path)
    sim.observers.append(_FrameFeeder(sim))
    _run_until(sim, 10)
    worker = sim.retarget_thread
    sim.stop()
    assert not sim._thread.is_alive() and worker is not None and not worker._thread.is_alive()
    assert read_sim_episode(sim.collection.last_path, allow_incomplete=True).n_ticks == sim.tick_count


def test_a_plan_made_before_a_revert_is_dropped_and_the_robot_holds(retargeter):
    sim = _loop(retargeter)
    sim.submit_hands(synthetic_message(SyntheticOperator(), 1, 0.0))
    sim._retarget_thread = RetargetThread(sim._plan, lead_s=0.0, wait_s=30.0)
    try:
        sim._retarget_thread.request(time.monotonic())
        while sim._retarget_thread._result is None:  # the plan is made (for the scene before the revert)
            time.sleep(0.001)
        sim.submit_action("revert")
        sim.tick()  # the revert runs first, then the stale plan is dropped
        assert sim.plans_dropped == 1 and sim.hand_seq_applied == 0
        np.testing.assert_array_equal(sim.last_command, sim.collection.scene.data.ctrl[:56])
    finally:
        sim._retarget_thread.stop()
