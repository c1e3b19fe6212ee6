import socket

import pytest

pytest.importorskip("viser", reason="the retarget view needs the viz extra: spd-retarget[viz]")

from spd_retarget import serve_retarget_view


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_retarget_view_serves_and_runs_ticks_of_the_synthetic_stream():
    assert serve_retarget_view(port=_free_port(), max_ticks=10) == 10


def test_without_viser_the_view_raises_the_packages_error_naming_the_extra(monkeypatch):
    import sys

    from spd_retarget import MissingDependencyError, SpdRetargetError

    monkeypatch.setitem(sys.modules, "viser", None)  # as if the viz extra were not installed
    with pytest.raises(MissingDependencyError, match=r"pip install 'spd-retarget\[viz\]'") as info:
        serve_retarget_view(port=_free_port(), max_ticks=1)
    assert isinstance(info.value, SpdRetargetError) and isinstance(info.value, ImportError)
