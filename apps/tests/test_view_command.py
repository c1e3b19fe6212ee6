"""The README's main command: `spd view --scene jenga` serves a page that shows the scene."""

import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest


def _wait_for_http(url: str, proc: subprocess.Popen, timeout_s: float = 90.0) -> str:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if proc.poll() is not None:
            raise AssertionError(f"spd view exited early: {proc.stdout.read()}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                return r.read().decode()
        except OSError:
            time.sleep(0.5)
    raise AssertionError(f"{url} did not answer in {timeout_s} s")


@pytest.mark.browser
def test_spd_view_serves_the_jenga_scene(browser, free_port):
    cmd = [
        sys.executable,
        "-m",
        "spd_apps.cli",
        "view",
        "--scene",
        "jenga",
        "--port",
        str(free_port),
        "--duration",
        "120",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        html = _wait_for_http(f"http://127.0.0.1:{free_port}/", proc)
        assert "<html" in html.lower()
        page = browser.new_page(viewport={"width": 800, "height": 600})
        page.goto(f"http://127.0.0.1:{free_port}/", wait_until="load")
        page.wait_for_selector("canvas")
        time.sleep(6)
        import cv2

        img = cv2.imdecode(np.frombuffer(page.screenshot(), np.uint8), cv2.IMREAD_COLOR)
        # Jenga bricks are light wood: a cluster of warm pixels (R > G > B) must be on screen.
        b, g, r = (img[..., i].astype(int) for i in range(3))
        wood = (r > 170) & (r - b > 40) & (g > b)
        assert wood.sum() > 200, wood.sum()
    finally:
        proc.terminate()
        proc.wait(20)


def test_unknown_scene_names_the_valid_scenes():
    r = subprocess.run(
        [sys.executable, "-m", "spd_apps.cli", "view", "--scene", "nope", "--duration", "1"],
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0
    assert "jenga" in r.stderr and "nope" in r.stderr


def test_spd_view_prints_the_url_viser_really_serves_when_the_port_is_taken():
    import re
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        cmd = [sys.executable, "-m", "spd_apps.cli", "view", "--scene", "jenga", "--port", str(port)]
        proc = subprocess.Popen(
            cmd + ["--duration", "60"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        )
        try:
            line = ""
            while " at http" not in line:
                line = proc.stdout.readline()
                assert line or proc.poll() is None, "spd view exited before printing its URL"
            url = re.search(r"(http://\S+)", line).group(1)
            assert not url.endswith(f":{port}"), f"printed the taken port: {line}"
            assert "<html" in _wait_for_http(url + "/", proc).lower()
        finally:
            proc.terminate()
            proc.wait(20)
