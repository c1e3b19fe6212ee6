import numpy as np

from spd_data._stats import NormStats, dataset_table, format_table
from spd_sim.joints import MIRROR_PERM, MIRROR_SIGN


def test_table_lists_scene_task_episodes_minutes_and_a_total(real_dataset):
    rows = dataset_table(real_dataset)
    assert [(r.scene, r.task, r.episodes) for r in rows] == [("kitchen", "pour", 2)]
    from spd_data._training_format import read_index

    total_steps = sum(e.n_steps for e in read_index(real_dataset)[0])
    assert rows[0].minutes == total_steps / 30 / 60
    text = format_table(rows)
    lines = text.splitlines()
    assert lines[0].split() == ["scene", "task", "episodes", "minutes"]
    assert lines[-1].split() == ["total", "2", f"{total_steps / 1800:.1f}"]


def test_symmetrized_stats_are_invariant_under_the_mirror_map():
    rng = np.random.default_rng(0)
    s = NormStats(
        rng.normal(size=56), rng.uniform(0.1, 1, 56), rng.normal(size=56), rng.uniform(0.1, 1, 56), 10
    )
    t = s.symmetrized()
    np.testing.assert_allclose(MIRROR_SIGN * t.proprio_mean[MIRROR_PERM], t.proprio_mean)
    np.testing.assert_allclose(t.proprio_std[MIRROR_PERM], t.proprio_std)
    np.testing.assert_allclose(t.symmetrized().actions_std, t.actions_std)
