"""`--domain {source,target}` of `spd script` and `spd eval` reaches the scenes their trials are built in."""

from __future__ import annotations

import pytest

from spd_apps.cli import command_parser
from spd_sim import HoldPolicy, SceneConfig, TargetDomain


def test_domain_names_map_to_scene_configs_and_bad_names_list_the_choices():
    from spd_apps.scene_domain import scene_config_for

    assert scene_config_for("source") == SceneConfig()
    assert scene_config_for("target") == SceneConfig(domain=TargetDomain())
    with pytest.raises(ValueError, match="source, target"):
        scene_config_for("real")


@pytest.mark.parametrize("command", ["script", "eval"])
def test_the_cli_takes_domain_source_by_default_and_refuses_others(command, capsys):
    parser = command_parser(command)
    assert parser.parse_args([]).domain == "source"
    assert parser.parse_args(["--domain", "target"]).domain == "target"
    with pytest.raises(SystemExit):
        parser.parse_args(["--domain", "real"])
    assert "source" in capsys.readouterr().err


def test_spd_script_domain_target_builds_every_episode_in_the_target_domain(monkeypatch):
    import spd_vr
    from spd_apps import cmd_script

    configs = []

    def fake_episode(task, seed, out, *, keep_failed, scene_config):
        configs.append(scene_config)
        return spd_vr.TrialResult(task, seed, 0, 3, 0, False, False, 1, 0.0, None)

    monkeypatch.setattr(spd_vr, "run_scripted_episode", fake_episode)
    args = command_parser("script").parse_args(
        ["--task", "mugs_hang_mug", "--episodes", "2", "--no-record", "--quiet", "--domain", "target"]
    )
    assert cmd_script.run(args) == 0
    assert configs == [SceneConfig(domain=TargetDomain())] * 2


@pytest.mark.parametrize("domain", ["source", "target"])
def test_spd_eval_domain_reaches_the_recorded_rollouts(domain, tmp_path):
    from spd_apps.cmd_eval import evaluate
    from spd_data import read_sim_episode

    evaluate({"a": HoldPolicy()}, ["mugs_hang_mug"], 1, None, 0.1, tmp_path, True, True, domain)
    (path,) = sorted((tmp_path / "rollouts").glob("*.h5"))
    values = read_sim_episode(path).task_sample["values"]
    assert any(k.startswith("domain/") for k in values) == (domain == "target")
