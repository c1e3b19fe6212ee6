"""LAN set-up: HTTPS + WSS with a self-signed certificate (`--tls-cert/--tls-key`), the token still required."""

import asyncio
import json
import shutil
import ssl
import subprocess
import urllib.request

import pytest
from websockets.asyncio.client import connect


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
    https = urllib.request.build_opener(
        urllib.request.ProxyHandler({}), urllib.request.HTTPSHandler(context=ctx)
    )
    with https.open(f"https://127.0.0.1:{server.port}/", timeout=20) as r:
        assert r.status == 200 and b"app.js" in r.read()
    # The headset's side in one event loop, as a browser has it. websockets' threaded (sync) client reads and
    # writes one TLS socket from two threads; with TLS 1.3 session tickets arriving while it sends its upgrade
    # request, that request sometimes never reaches the server (1 run in ~6 here): a client-side race.
    # 127.0.0.1 rather than "localhost", which may resolve to ::1 first, where the server does not listen.
    first, second = asyncio.run(_two_headsets(server, ctx))
    assert first["type"] == "scene" and first["can_drive"]
    assert second["type"] == "scene" and second["can_drive"] is False
    # A certificate the client does not trust is refused: the test can fail.
    with pytest.raises(ssl.SSLCertVerificationError):
        asyncio.run(_first_message(f"wss://127.0.0.1:{server.port}/ws", ssl.create_default_context()))


async def _first_message(url: str, ctx: ssl.SSLContext) -> dict:
    async with connect(
        url, ssl=ctx, open_timeout=20, proxy=None, max_size=None, max_queue=None, compression=None
    ) as ws:
        return json.loads(await asyncio.wait_for(ws.recv(), 20))


async def _two_headsets(server, ctx: ssl.SSLContext) -> tuple[dict, dict]:
    """The first message of a connection with the session token, then of one without (view only)."""
    base = f"wss://127.0.0.1:{server.port}/ws"
    return await _first_message(f"{base}?token={server.token}", ctx), await _first_message(base, ctx)
