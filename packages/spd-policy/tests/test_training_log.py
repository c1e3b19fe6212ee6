"""TrainingLog: loss.csv always; loss.png only with the `plot` extra (matplotlib), else a clear error."""

from __future__ import annotations

import sys

import pytest

from spd_policy import SpdPolicyError
from spd_policy._errors import MissingExtraError
from spd_policy._training_log import TrainingLog


def _log_with_rows(tmp_path, n_rows: int) -> TrainingLog:
    log = TrainingLog(tmp_path, total_steps=10, quiet=True)
    for step in range(1, n_rows + 1):
        log.log(step, loss=1.0 / step, lr=1e-3)
    return log


def test_plot_without_matplotlib_raises_an_import_error_naming_the_plot_extra(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    log = _log_with_rows(tmp_path, 3)
    with pytest.raises(MissingExtraError, match=r"spd-policy\[plot\]") as info:
        log.plot()
    assert isinstance(info.value, ImportError) and isinstance(info.value, SpdPolicyError)
    assert not log.png_path.exists()


def test_plot_if_installed_without_matplotlib_keeps_the_csv_and_notes_once(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    log = _log_with_rows(tmp_path, 3)
    assert log.plot_if_installed() is None
    assert log.plot_if_installed() is None
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "spd-policy[plot]" in err
    assert len(log.read()) == 3 and not log.png_path.exists()


def test_plot_with_no_rows_needs_no_matplotlib(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    assert _log_with_rows(tmp_path, 0).plot() is None


def test_plot_with_matplotlib_writes_the_png(tmp_path):
    pytest.importorskip("matplotlib", reason="the plot extra (spd-policy[plot]) is not installed")
    log = _log_with_rows(tmp_path, 3)
    assert log.plot() == log.png_path
    assert log.png_path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
