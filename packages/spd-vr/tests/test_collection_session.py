"""Collection semantics on a real scene: the contact rule, exact revert, skip, done, crash safety."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import mujoco
import numpy as np
import pytest

from spd_data import read_sim_episode, replay_sim_episode
from spd_sim import PALM_BODIES, joints, tasks
from spd_vr import Collection, CollectionConfig
from spd_vr._collection_session import hand_contacts


@pytest.fixture
def collection(tmp_path):
    c = Collection(CollectionConfig(scene="jenga", task="jenga_tower", out_dir=tmp_path, seed=3))
    yield c
    c.close(complete=False)


def _run(c: Collection, ticks: int, rng=None) -> None:
    """Record and step like the sim loop does, with small random targets around the current ones."""
    rng = rng or np.random.default_rng(0)
    for _ in range(ticks):
        cmd = joints.clip_to_limits(c.scene.data.ctrl[:56] + rng.normal(0, 0.01, 56))
        c.record(time.monotonic_ns(), cmd, hand_contacts(c.scene))
        c.scene.step(cmd)


def _put_object_in_hand(c: Collection, side: str = "right") -> None:
    """Teleport the first free object onto the palm so they overlap (a real contact after mj_forward)."""
    m, d = c.scene.model, c.scene.data
    palm = m.body(PALM_BODIES[side]).id
    geom = next(g for g in range(m.ngeom) if m.geom_bodyid[g] == palm and m.geom_contype[g])
    obj = c.scene.objects[0]
    jnt = m.body(obj.body).jntadr[0]
    adr = m.jnt_qposadr[jnt]
    d.qpos[adr : adr + 3] = d.geom_xpos[geom]
    mujoco.mj_forward(m, d)


def test_checkpoint_is_refused_while_a_hand_touches_an_object(collection):
    ok = collection.apply("checkpoint", time.monotonic_ns())
    assert ok.accepted and ok.cue == "checkpoint" and len(collection.checkpoints) == 2
    _put_object_in_hand(collection, "right")
    assert hand_contacts(collection.scene) == (False, True)
    refused = collection.apply("checkpoint", time.monotonic_ns())
    assert not refused.accepted and refused.cue == "checkpoint_refused" and "right hand" in refused.text
    assert len(collection.checkpoints) == 2


def test_revert_restores_the_last_checkpoint_exactly(collection):
    _run(collection, 20)
    collection.apply("checkpoint", time.monotonic_ns())
    saved = collection.scene.get_state()
    _run(collection, 30)
    assert not np.array_equal(collection.scene.get_state(), saved)
    out = collection.apply("revert", time.monotonic_ns())
    assert out.cue == "revert" and "checkpoint 1" in out.text
    np.testing.assert_array_equal(collection.scene.get_state(), saved)  # bit for bit


def test_revert_without_a_checkpoint_goes_back_to_the_episode_start(collection):
    start = collection.scene.get_state()
    _run(collection, 10)
    collection.apply("revert", time.monotonic_ns())
    np.testing.assert_array_equal(collection.scene.get_state(), start)


def test_skip_discards_the_episode_and_resets_to_a_new_draw(collection, tmp_path):
    _run(collection, 10)
    first = collection.last_path
    old_seed = collection.sample.seed
    out = collection.apply("skip", time.monotonic_ns())
    assert out.cue == "skip"
    assert not first.exists() and (tmp_path / "skipped" / first.name).exists()
    assert collection.episode == 2 and collection.sample.seed != old_seed and collection.ticks == 0
    skipped = read_sim_episode(tmp_path / "skipped" / first.name, allow_incomplete=True)
    assert not skipped.complete and skipped.events[-1].kind == "skip"


def test_pause_records_nothing_and_marks_the_resume_row(collection, tmp_path):
    _run(collection, 10)
    collection.apply("pause", time.monotonic_ns())
    _run(collection, 5)  # the loop does not step while paused; recording is off regardless
    assert collection.ticks == 10
    collection.apply("resume", time.monotonic_ns())
    _run(collection, 5)
    path = collection.last_path
    collection.apply("done", time.monotonic_ns())
    ep = read_sim_episode(path)
    assert ep.n_ticks == 15 and ep.reset[10] and [e.kind for e in ep.events] == ["pause", "resume"]


def test_done_writes_a_complete_episode_that_replays_bit_exactly(collection):
    _run(collection, 30)
    collection.apply("checkpoint", time.monotonic_ns())
    _run(collection, 20)
    collection.apply("revert", time.monotonic_ns())
    _run(collection, 20)
    path = collection.last_path
    out = collection.apply("done", time.monotonic_ns())
    assert out.cue == "done" and collection.saved == 1 and collection.episode == 2
    ep = read_sim_episode(path)
    assert ep.complete and ep.n_ticks == 70
    assert [e.kind for e in ep.events] == ["checkpoint", "revert"]
    assert ep.task_sample["task"] == "jenga_tower"

    def build(sample):
        scene = tasks.reconstruct(sample)
        return scene.model, scene.get_state()

    report = replay_sim_episode(ep, build)
    assert report.bit_exact and report.ticks_compared == 68 and report.ticks_reset == 2


def test_a_killed_collector_loses_at_most_a_second(tmp_path):
    script = textwrap.dedent(
        f"""
        import time, numpy as np
        from spd_vr import Collection, CollectionConfig
        c = Collection(CollectionConfig(scene="jenga", task="jenga_tower", out_dir={str(tmp_path)!r}, seed=1))
        print(c.last_path, flush=True)
        n = 0
        next_t = time.monotonic()
        while True:
            c.record(time.monotonic_ns(), c.scene.data.ctrl[:56].copy(), (False, False))
            c.scene.step()
            n += 1
            print(n, flush=True)
            next_t += 1 / 60
            time.sleep(max(0.0, next_t - time.monotonic()))
        """
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=os.environ)
    path = proc.stdout.readline().strip()
    last = 0
    for line in proc.stdout:
        last = int(line)
        if last >= 150:
            break
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    ep = read_sim_episode(path, allow_incomplete=True)
    assert not ep.complete
    assert last - 60 <= ep.n_ticks <= last  # at most one second (60 ticks) lost


def test_a_task_of_another_scene_is_refused_naming_the_valid_ones(tmp_path):
    from spd_vr import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="jenga_tower"):
        Collection(CollectionConfig(scene="jenga", task="mugs_hang_mug", out_dir=tmp_path))
