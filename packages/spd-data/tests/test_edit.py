import h5py
import numpy as np
import pytest

from spd_data._edit import delete_episodes, merge_datasets, split_episode
from spd_data._errors import DatasetError, InvalidConfigError
from spd_data._training_format import TrainingFormatConfig, build_training_dataset, read_index


@pytest.fixture
def small_dataset(tmp_path, record_sim_episode):
    for name in ("a", "b", "c"):
        record_sim_episode(tmp_path / "src" / f"{name}.h5", n_ticks=96, revert_at=None)
    out = tmp_path / "ds"
    build_training_dataset(tmp_path / "src", out, TrainingFormatConfig(image_stride=8))
    return out


def _digest(path):
    with h5py.File(path) as f:
        return {k: f[k][:].tobytes() for k in ("t_ns", "proprio", "actions")}


def test_delete_removes_only_the_named_episodes_and_rebuilds_the_index(small_dataset):
    before_c = _digest(small_dataset / "episodes" / "c_s0.h5")
    delete_episodes(small_dataset, ["b_s0"])
    entries, _ = read_index(small_dataset)
    assert [e.episode_id for e in entries] == ["a_s0", "c_s0"]
    assert _digest(small_dataset / "episodes" / "c_s0.h5") == before_c


def test_delete_of_an_unknown_episode_deletes_nothing_and_lists_the_episodes(small_dataset):
    with pytest.raises(InvalidConfigError, match=r"no episode 'zz'.*a_s0"):
        delete_episodes(small_dataset, ["a_s0", "zz"])
    assert len(read_index(small_dataset)[0]) == 3


def test_split_then_the_two_halves_hold_the_original_steps(small_dataset):
    with h5py.File(small_dataset / "episodes" / "a_s0.h5") as f:
        proprio, images = f["proprio"][:], f["images"][:]
    a, b = split_episode(small_dataset, "a_s0", 16)
    entries = {e.episode_id: e for e in read_index(small_dataset)[0]}
    assert set(entries) == {"a_s0_a", "a_s0_b", "b_s0", "c_s0"}
    assert entries[a].n_steps == 16 and entries[b].n_steps == 32
    with h5py.File(small_dataset / entries[a].file) as fa, h5py.File(small_dataset / entries[b].file) as fb:
        np.testing.assert_array_equal(np.concatenate([fa["proprio"][:], fb["proprio"][:]]), proprio)
        np.testing.assert_array_equal(np.concatenate([fa["images"][:], fb["images"][:]]), images)
        assert fb.attrs["source_span"].tolist() == [16, 48]
    with pytest.raises(InvalidConfigError, match="multiple of the image stride 8"):
        split_episode(small_dataset, "b_s0", 5)


def test_merge_copies_episodes_and_refuses_duplicate_ids(small_dataset, tmp_path, record_sim_episode):
    record_sim_episode(tmp_path / "src2" / "d.h5", n_ticks=96, revert_at=None)
    other = tmp_path / "ds2"
    build_training_dataset(tmp_path / "src2", other, TrainingFormatConfig(image_stride=8))
    merged = tmp_path / "merged"
    assert merge_datasets(merged, [small_dataset, other]) == 4
    assert [e.episode_id for e in read_index(merged)[0]] == ["a_s0", "b_s0", "c_s0", "d_s0"]
    assert len(read_index(small_dataset)[0]) == 3  # inputs untouched
    with pytest.raises(DatasetError, match="exists in the merge"):
        merge_datasets(merged, [other])
