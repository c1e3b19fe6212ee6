"""Fixtures shared by every package's tests: a real headless Chromium, GPU detection, free ports.

Browser tests drive Debian's `chromium` through Playwright's Python driver (never a downloaded browser).
Without chromium the browser tests skip locally, and fail under CI (CI=true), where `.ci/run` installs it.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import socket

import pytest

# Mesa's llvmpipe (MuJoCo's EGL offscreen rendering here) and Triton (pulled in by torch.compile and
# FlexAttention) each carry their own LLVM; loading Triton after Mesa segfaults the process. Tests of several
# packages share one pytest process, so load Triton first when it is installed.
if importlib.util.find_spec("triton") is not None:
    import triton  # noqa: F401

CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-gl=swiftshader",
    "--enable-unsafe-swiftshader",
    "--ignore-gpu-blocklist",
]


BROWSER_TIMEOUT_MS = 180_000
"""Every Playwright wait of a page (navigation, selectors, functions, clicks, screenshots): far above what an
idle box needs (seconds), so a loaded 2-core box (Chromium's software GL beside the simulation) makes a browser
test slower, never a failure. Pages come from the `browser` fixture with this default; tests pass no timeout."""


class _Browser:
    """The Playwright Browser, with `new_page` giving pages whose waits default to `BROWSER_TIMEOUT_MS`."""

    def __init__(self, browser):
        self._browser = browser

    def new_page(self, **kwargs):
        page = self._browser.new_page(**kwargs)
        page.set_default_timeout(BROWSER_TIMEOUT_MS)
        page.set_default_navigation_timeout(BROWSER_TIMEOUT_MS)
        return page

    def __getattr__(self, name):
        return getattr(self._browser, name)


def chromium_path() -> str | None:
    for name in ("chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.fixture(scope="module")
def browser():
    """A Playwright Browser on Debian's headless Chromium, one per test module.

    Module scope, not session: Playwright's sync API keeps an asyncio loop running in the main thread while
    it is open, and tests that later call `asyncio.run` (WebSocket protocol tests) would fail beside it."""
    path = chromium_path()
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed; .ci/run should have installed Debian's chromium")
        pytest.skip("Debian's chromium is not installed (apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, args=CHROMIUM_ARGS, headless=True)
        yield _Browser(b)
        b.close()


@pytest.fixture
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def has_cuda() -> bool:
    try:
        import torch

        return torch.cuda.is_available()
    except ImportError:
        return False


def pytest_collection_modifyitems(config, items):
    if has_cuda():
        return
    skip_gpu = pytest.mark.skip(reason="needs a CUDA GPU (none visible to torch)")
    for item in items:
        if "gpu" in item.keywords:
            item.add_marker(skip_gpu)
