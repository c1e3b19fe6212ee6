"""LAN set-up: HTTPS + WSS with a self-signed certificate (`--tls-cert/--tls-key`), the token still required."""

import json
import shutil
import ssl
import subprocess
import urllib.request

import pytest
from websockets.sync.client import connect


@pytest.fixture
def self_signed(tmp_path):
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-keyout",
            str(key),
            "-out",
            str(cert),
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=DNS:localhost,IP:127.0.0.1",
        ],
        check=True,
        capture_output=True,
    )
    return cert, key


def test_page_and_websocket_are_served_over_tls(make_server, self_signed):
    cert, key = self_signed
    server = make_server(record=False, tls_cert=cert, tls_key=key)
    assert server.url.startswith("https://localhost:")
    ctx = ssl.create_default_context(cafile=str(cert))
    with urllib.request.urlopen(f"https://localhost:{server.port}/", context=ctx, timeout=20) as r:
        assert r.status == 200 and b"app.js" in r.read()
    with connect(f"wss://localhost:{server.port}/ws?token={server.token}", ssl=ctx, open_timeout=20) as ws:
        scene = json.loads(ws.recv(timeout=20))
        assert scene["type"] == "scene" and scene["can_drive"]
    with connect(f"wss://localhost:{server.port}/ws", ssl=ctx, open_timeout=20) as ws:
        assert json.loads(ws.recv(timeout=20))["can_drive"] is False
