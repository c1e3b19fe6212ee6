"""Plate racking by the dishes script: after the hook lift, the claw stands the plate upright in a rack slot
(rubric `plate_racking`, the "racked" point); what the operator reads off the rack matches the asset."""

from __future__ import annotations

import numpy as np
import pytest

from spd_vr._scripted.dishes import rack_try, rack_view
from spd_vr._scripted.operator import Operator

SEED = 1
"""The first plate (plate_0, hooked by the left hand) stands in a rack slot, released, within `RACKED_S`."""
RACKED_S = 45.0


def operator_for(task: str, seed: int) -> Operator:
    from spd_sim import tasks

    scene, _ = tasks.reset_task(task, seed=seed)
    return Operator(scene, np.random.default_rng([seed, 7919]))


@pytest.mark.slow
def test_the_first_plate_stands_in_the_rack_released_and_records_a_valid_episode(tmp_path):
    from spd_data import validate_episode
    from spd_vr._scripted import run_scripted_episode

    result = run_scripted_episode("dishes_rack_dishes", SEED, tmp_path, max_duration_s=RACKED_S)
    # One plate lifted (+1) and standing in the rack, touched by no hand (+1); the other not touched yet.
    assert result.score == 2, result
    validate_episode(result.path)


@pytest.mark.parametrize("seed", [0, 3])
def test_the_rack_seen_by_the_operator_is_the_sampled_rack(seed):
    """What the script reads off the compiled model (spd-sim's asset constants are private to it): evenly
    spaced slots between the pins, pins standing above the floor, the rack turned by the sampled yaw."""
    op = operator_for("dishes_rack_dishes", seed)
    rack = rack_view(op)
    gaps = np.diff(rack.slot_y_m)
    assert len(rack.slot_y_m) >= 2 and np.all(gaps > 0.005), rack.slot_y_m
    np.testing.assert_allclose(gaps, gaps[0], atol=1e-9)
    assert rack.pin_top_m > rack.floor_top_m + 0.01
    yaw = float(op.scene.sample.values["dishes/rack_yaw_rad"])
    np.testing.assert_allclose(rack.R_world[:2, 1], [-np.sin(yaw), np.cos(yaw)], atol=1e-9)
    # A slot's world centre sits between two pins of a row, on the floor.
    pins = [op.scene.model.geom(f"dish_rack_pin_0_{k:02d}").id for k in (0, 1)]
    mid = 0.5 * (op.scene.data.geom_xpos[pins[0]] + op.scene.data.geom_xpos[pins[1]])
    slot = rack.slot_world_m(0)
    across = rack.R_world[:, 1]
    assert float((slot - mid) @ across) == pytest.approx(0.0, abs=1e-9)
    assert slot[2] == pytest.approx(rack.floor_top_m)


def test_the_slot_is_on_the_carrying_hands_half_of_the_rack_and_the_moves_vary_with_the_seed():
    tries = {"left": [], "right": []}
    for seed in range(6):
        op = operator_for("dishes_rack_dishes", seed)
        rack = rack_view(op)
        for side in tries:
            go = rack_try(op, rack, side)
            y = rack.slot_y_m[go.slot]
            assert (y > 0) == (side == "left")
            tries[side].append(go)
    for side, gos in tries.items():
        assert len({g.slot for g in gos}) >= 2, side
        assert len({round(g.lean_rad, 6) for g in gos}) == len(gos)
