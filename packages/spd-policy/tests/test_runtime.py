"""The checkpoint carries the data's normalisation, and `PolicyRuntime` steps the engine in joint units."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from spd_policy._checkpoint import latest_checkpoint, load_normalization
from spd_policy._errors import CheckpointError, InvalidInputError, SpdPolicyError
from spd_policy._inference import InferenceEngine
from spd_policy._model import PolicyConfig
from spd_policy._normalization import NORM_STATS_JSON, Normalization
from spd_policy._runtime import PolicyRuntime
from spd_policy._synthetic import SyntheticTask
from spd_policy._train import TrainConfig, Trainer

from .conftest import make_policy

_TOLERANCE = 1e-6
"""float32 engine output scaled by std ~1 in float64: the runtime adds no error of its own."""


def _norm(dim: int, seed: int = 0) -> Normalization:
    rng = np.random.default_rng(seed)
    return Normalization(
        rng.normal(0, 0.5, dim),
        rng.uniform(0.1, 2.0, dim),
        rng.normal(0, 0.5, dim),
        rng.uniform(0.1, 2.0, dim),
    )


@dataclasses.dataclass
class _SourceWithStats:
    """A data source that, like spd-data's `policy_source`, says how its joints were normalised."""

    task: SyntheticTask
    norm_stats: dict

    def batch(self, step: int):
        return self.task.batch(step)


def _train(tmp_path, data=None, steps=2) -> TrainConfig:
    model = PolicyConfig.tiny(seq_steps=16)
    cfg = TrainConfig(
        run_dir=str(tmp_path), steps=steps, batch_size=2, quiet=True, ckpt_every=10**9, model=model
    )
    if data is not None:
        data = _SourceWithStats(SyntheticTask(model, 2), data)
    Trainer(cfg, data).run()
    return cfg


def test_the_trainer_writes_the_sources_normalisation_into_the_checkpoint(tmp_path):
    norm = _norm(56)
    _train(tmp_path, data={**norm.to_json(), "n_steps": 123})  # spd-data's layout: extra keys ignored
    folder = latest_checkpoint(tmp_path)
    assert (folder / NORM_STATS_JSON).is_file()
    assert load_normalization(tmp_path).equals(norm)
    runtime = PolicyRuntime.load(tmp_path)
    assert runtime.norm.equals(norm) and runtime.checkpoint == str(folder)


def test_a_checkpoint_without_normalisation_names_the_way_out(tmp_path):
    _train(tmp_path)  # the synthetic task has no statistics
    with pytest.raises(CheckpointError, match=r"norm_stats\.json"):
        PolicyRuntime.load(tmp_path)
    runtime = PolicyRuntime.load(tmp_path, norm=Normalization.identity(56))
    assert runtime.norm.equals(Normalization.identity(56))


def test_the_runtime_normalises_steps_the_engine_and_returns_radians():
    cfg = PolicyConfig.tiny()
    model = make_policy(cfg)
    norm = _norm(cfg.action_dim, seed=1)
    runtime = PolicyRuntime(model, norm, seed=7)
    reference = InferenceEngine(model, batch_size=1)
    gen = torch.Generator().manual_seed(7)
    rng = np.random.default_rng(2)
    h, w = cfg.image_hw
    got = 0
    for k in range(2 * cfg.image_every_steps):
        q, prev = rng.normal(0, 0.3, cfg.action_dim), rng.normal(0, 0.3, cfg.action_dim)
        image_step = runtime.is_image_step()
        assert image_step == (k % cfg.image_every_steps == 0)
        images = rng.integers(0, 255, (cfg.n_cameras, h, w, 3), dtype=np.uint8) if image_step else None
        actions = runtime.step(q, prev, k / 30, images)
        noise = torch.randn(1, cfg.chunk_size, cfg.action_dim, generator=gen)
        expect = reference.step(
            torch.as_tensor((q - norm.proprio_mean) / norm.proprio_std, dtype=torch.float32)[None],
            torch.as_tensor((prev - norm.actions_mean) / norm.actions_std, dtype=torch.float32)[None],
            k / 30,
            None if images is None else torch.as_tensor(images).permute(0, 3, 1, 2)[None],
            noise=noise,
        )
        assert (actions is None) == (expect is None)
        if actions is not None:
            got += 1
            assert actions.shape == (cfg.execute_steps, cfg.action_dim)
            want = expect[0].double().numpy() * norm.actions_std + norm.actions_mean
            np.testing.assert_allclose(actions, want, rtol=_TOLERANCE, atol=_TOLERANCE)
            assert np.abs(actions - norm.actions_mean).mean() > 0.05  # not trivially the mean
    assert got == 2


def test_an_image_step_without_images_is_refused(tiny_model):
    runtime = PolicyRuntime(tiny_model, Normalization.identity(56))
    with pytest.raises(InvalidInputError, match="image step"):  # a ValueError of spd_policy's
        runtime.step(np.zeros(56), np.zeros(56), 0.0, None)


def test_a_new_session_shares_the_model_but_not_the_cache(tiny_model):
    runtime = PolicyRuntime(tiny_model, Normalization.identity(56))
    h, w = tiny_model.cfg.image_hw
    runtime.step(np.zeros(56), np.zeros(56), 0.0, np.zeros((3, h, w, 3), np.uint8))
    other = runtime.new_session()
    assert other.model is runtime.model and other.engine is not runtime.engine
    assert other.is_image_step() and not runtime.is_image_step()


def test_normalisation_statistics_are_checked_and_round_trip_through_json(tmp_path):
    norm = _norm(56, seed=3)
    norm.write(tmp_path / "n.json")
    assert Normalization.read(tmp_path / "n.json").equals(norm)
    assert json.loads((tmp_path / "n.json").read_text()).keys() == norm.to_json().keys()
    with pytest.raises(SpdPolicyError, match="> 0"):
        Normalization(np.zeros(3), np.array([1.0, 0.0, 1.0]), np.zeros(3), np.ones(3))
    with pytest.raises(SpdPolicyError, match="actions_std"):
        Normalization.from_json({"proprio_mean": [0.0], "proprio_std": [1.0], "actions_mean": [0.0]})
