"""The `spd` command: every subcommand is registered, imports, has --help; errors are one clear line."""

from __future__ import annotations

import importlib

import pytest

from spd_apps import cli

EXPECTED = {
    "collect", "teleop", "render", "data", "train", "finetune", "deploy", "eval", "serve", "script",
    "view", "bench", "doctor", "demo",
}  # fmt: skip


def test_every_issue_command_is_in_the_registry():
    assert set(cli.COMMANDS) >= EXPECTED


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_each_command_module_imports_and_builds_its_parser(name):
    module = importlib.import_module(cli.COMMANDS[name][0])
    assert hasattr(module, "run")
    parser = cli.command_parser(name)
    if getattr(module, "PASSTHROUGH", False):
        assert parser is None
    else:
        assert parser.prog == f"spd {name}"


def test_command_parser_names_the_commands_for_an_unknown_one():
    with pytest.raises(LookupError, match=r"choose one of: .*deploy"):
        cli.command_parser("frobnicate")


@pytest.mark.parametrize(
    "name", ["render", "data", "deploy", "eval", "serve", "script", "doctor", "demo", "train"]
)
def test_help_exits_zero_and_explains_the_command(name, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([name, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert f"spd {name}" in out and len(out.splitlines()) > 5


def test_unknown_command_lists_the_valid_ones(capsys):
    with pytest.raises(SystemExit):
        cli.main(["frobnicate"])
    assert "choose one of" in capsys.readouterr().err


def test_a_missing_library_part_fails_with_a_message_naming_it(monkeypatch, capsys):
    from spd_apps import cmd_collect

    monkeypatch.setattr(cmd_collect, "CANDIDATES", [("spd_vr.not_landed_yet", "main")])
    assert cli.main(["collect"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spd collect: error: spd-vr does not provide `spd_vr.not_landed_yet.main`")


def test_library_errors_print_one_line_without_a_traceback(capsys):
    assert cli.main(["deploy", "--task", "jenga_tower_extract"]) == 2
    assert "give a checkpoint or --server" in capsys.readouterr().err
    assert cli.main(["data", "stats", "/nonexistent/dataset"]) == 2
    assert capsys.readouterr().err.startswith("spd data: error:")


def test_render_shards_over_devices_and_refuses_mixed_device_flags(tmp_path, capsys):
    """`spd render --devices` runs spd-data's sharded render (here two CPU-renderer processes on a dataset
    of no sim episodes: nothing to render, index rebuilt) and refuses --device alongside."""
    from spd_apps import cli
    from spd_data import rebuild_index

    ds = tmp_path / "ds"
    (ds / "episodes").mkdir(parents=True)
    rebuild_index(ds)
    assert cli.main(["render", str(ds), "--devices", "cpu,cpu", "--quiet"]) == 0
    assert "on cpu, cpu" in capsys.readouterr().out
    assert cli.main(["render", str(ds), "--devices", "cpu", "--device", "cpu"]) == 2
    assert "--devices takes neither" in capsys.readouterr().err
