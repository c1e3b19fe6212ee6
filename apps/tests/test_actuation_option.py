"""`--actuation {servo,follower}` of `spd script` and `spd eval` reaches the scenes their trials are built in."""

from __future__ import annotations

import pytest

from spd_apps.cli import command_parser
from spd_hw import FollowerActuation
from spd_sim import HoldPolicy, SceneConfig


def test_actuation_names_map_to_scene_configs_and_bad_names_list_the_choices():
    from spd_apps.scene_actuation import with_actuation

    assert with_actuation(SceneConfig(), "servo") == SceneConfig()
    assert with_actuation(SceneConfig(), "follower").actuation is FollowerActuation
    assert with_actuation(SceneConfig(), "follower") == with_actuation(SceneConfig(), "follower")
    with pytest.raises(ValueError, match="servo, follower"):
        with_actuation(SceneConfig(), "ideal")


@pytest.mark.parametrize("command", ["script", "eval"])
def test_the_cli_takes_actuation_servo_by_default_and_refuses_others(command, capsys):
    parser = command_parser(command)
    assert parser.parse_args([]).actuation == "servo"
    assert parser.parse_args(["--actuation", "follower"]).actuation == "follower"
    with pytest.raises(SystemExit):
        parser.parse_args(["--actuation", "torque"])
    assert "follower" in capsys.readouterr().err


def test_spd_script_actuation_follower_builds_every_episode_on_the_follower(monkeypatch):
    import spd_vr
    from spd_apps import cmd_script

    configs = []

    def fake_episode(task, seed, out, *, keep_failed, scene_config):
        configs.append(scene_config)
        return spd_vr.TrialResult(task, seed, 0, 3, 0, False, False, 1, 0.0, None)

    monkeypatch.setattr(spd_vr, "run_scripted_episode", fake_episode)
    args = command_parser("script").parse_args(
        ["--task", "mugs_hang_mug", "--episodes", "2", "--no-record", "--quiet", "--actuation", "follower"]
    )
    assert cmd_script.run(args) == 0
    assert len(configs) == 2 and all(c.actuation is FollowerActuation for c in configs)


def test_spd_eval_actuation_follower_runs_its_trials_on_the_follower(monkeypatch, tmp_path):
    """A real (short) trial: the scene the rollout builds has a FollowerActuation driving its arms."""
    from spd_apps.cmd_eval import evaluate

    seen = []
    real_init = FollowerActuation.__init__

    def spy(self, scene, config=None):
        seen.append(scene)
        real_init(self, scene) if config is None else real_init(self, scene, config)

    monkeypatch.setattr(FollowerActuation, "__init__", spy)
    evaluate(
        {"a": HoldPolicy()}, ["mugs_hang_mug"], 1, None, 0.1, tmp_path, False, True, "source", "follower"
    )
    assert len(seen) == 1 and isinstance(seen[0].actuation, FollowerActuation)


def test_a_follower_episode_is_recorded_as_follower_actuation():
    """The name `run_trial` writes into each episode (`spd_data.SimEpisode.actuation`) for `--actuation`."""
    from spd_apps.scene_actuation import with_actuation
    from spd_sim import actuation_name

    assert actuation_name(with_actuation(SceneConfig(), "follower").actuation) == "FollowerActuation"
    assert actuation_name(with_actuation(SceneConfig(), "servo").actuation) == "servo"
