"""`spd demo --quick` runs the whole pipeline and writes the report it prints."""

from __future__ import annotations

import json


def test_quick_demo_writes_loss_curve_stage_plot_and_summary(tmp_path, capsys):
    from spd_apps import cli

    out = tmp_path / "demo"
    assert cli.main(["demo", "--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    report = out / "report"
    assert f"report in {report}/" in printed
    for name in ("loss.png", "stages.png", "summary.txt", "eval.md", "eval.csv"):
        assert (report / name).stat().st_size > 0, name
    assert (report / "loss.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((report / "summary.json").read_text())
    assert summary["train"]["steps"] == 10 and summary["eval"]["trials"] == 1
    assert summary["episodes_kept"] >= 1
    assert len(list((report / "rollouts").glob("*.h5"))) == 1
    text = (report / "summary.txt").read_text()
    assert "scripted collection" in text and "evaluation" in text and "wall time" in text
