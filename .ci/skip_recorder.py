"""pytest plugin for `.ci/isolated`: writes the node id of every skipped test (and skipped module) to a file.

Loaded with `-p skip_recorder` (`.ci/` on PYTHONPATH) and `SPD_SKIPPED_OUT=<path>`; one JSON object per line:
{"nodeid": ..., "reason": ...}. The extras run re-runs exactly these node ids with the extras installed.
"""

from __future__ import annotations

import json
import os


def _reason(report) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:  # (path, lineno, "Skipped: reason")
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


def _write(report) -> None:
    path = os.environ.get("SPD_SKIPPED_OUT")
    if not path or not report.skipped:
        return
    if getattr(report, "wasxfail", None) is not None:  # xfail is not a skip of a missing extra
        return
    with open(path, "a") as f:
        f.write(json.dumps({"nodeid": report.nodeid, "reason": _reason(report)}) + "\n")


def pytest_collectreport(report) -> None:
    """A module skipped at import (module-level `pytest.importorskip`)."""
    _write(report)


def pytest_runtest_logreport(report) -> None:
    """A test skipped in setup (a fixture, a marker) or in its call (`pytest.importorskip` in the body)."""
    if report.when in ("setup", "call"):
        _write(report)
