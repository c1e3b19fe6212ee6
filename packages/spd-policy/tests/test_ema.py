import pytest
import torch
from torch import nn

from spd_policy._ema import Ema, ema_decay


def test_decay_for_a_twenty_step_half_life():
    assert ema_decay(20) == pytest.approx(0.5 ** (1 / 20))
    assert ema_decay(20) ** 20 == pytest.approx(0.5, abs=1e-12)


def test_a_step_change_is_half_absorbed_after_one_half_life():
    model = nn.Linear(3, 2, bias=False)
    nn.init.zeros_(model.weight)
    ema = Ema(model, half_life_steps=20)
    with torch.no_grad():
        model.weight.fill_(1.0)
    for _ in range(20):
        ema.update(model)
    torch.testing.assert_close(ema.shadow["weight"], torch.full((2, 3), 0.5), rtol=0, atol=1e-6)
    for _ in range(20):
        ema.update(model)
    torch.testing.assert_close(ema.shadow["weight"], torch.full((2, 3), 0.75), rtol=0, atol=1e-6)


def test_copy_to_writes_the_average_and_skips_frozen_parameters():
    model = nn.Sequential(nn.Linear(2, 2), nn.Linear(2, 2))
    model[0].weight.requires_grad_(False)
    ema = Ema(model)
    assert "0.weight" not in ema.shadow
    ema.shadow["1.bias"].fill_(7.0)
    ema.copy_to(model)
    assert torch.equal(model[1].bias, torch.full((2,), 7.0))
