import torch

from spd_policy._model import Policy, PolicyConfig
from spd_policy._optim import OptimConfig, build_optimizers, split_parameters


def test_muon_and_adamw_split_is_complete_and_disjoint():
    model = Policy(PolicyConfig.tiny())
    muon, adamw = split_parameters(model)
    trainable = {n for n, p in model.named_parameters() if p.requires_grad}
    assert set(muon) | set(adamw) == trainable
    assert not set(muon) & set(adamw)
    opts = build_optimizers(model, OptimConfig())
    ids = [id(p) for o in opts for g in o.param_groups for p in g["params"]]
    assert len(ids) == len(set(ids)) == len(trainable)


def test_muon_gets_only_2d_trunk_matrices_and_every_one_of_them():
    model = Policy(PolicyConfig.tiny())
    muon, adamw = split_parameters(model)
    assert muon and all(p.ndim == 2 for p in muon.values())
    assert all(n.startswith(("blocks.", "xattn.", "pool.")) for n in muon)
    assert not [n for n, p in adamw.items() if p.ndim == 2 and n.startswith(("blocks.", "xattn."))]
    assert "action_in.weight" in adamw and "proprio_in.weight" in adamw and "action_out.weight" in adamw


def test_frozen_encoder_is_in_no_optimizer():
    model = Policy(PolicyConfig.tiny())
    muon, adamw = split_parameters(model)
    assert not [n for n in [*muon, *adamw] if n.startswith("encoder.")]


def test_muon_uses_the_documented_learning_rate_adjustment():
    model = Policy(PolicyConfig.tiny())
    muon, adamw = build_optimizers(model, OptimConfig())
    assert isinstance(muon, torch.optim.Muon) and isinstance(adamw, torch.optim.AdamW)
    g = muon.param_groups[0]
    assert g["adjust_lr_fn"] == "match_rms_adamw" and g["lr"] == 1e-3 and g["weight_decay"] == 0.1
