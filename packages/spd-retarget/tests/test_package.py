import subprocess
import sys


def test_importing_the_library_pulls_no_torch_viser_or_socket_libraries():
    code = (
        "import sys, spd_retarget; "
        "bad = [m for m in ('torch', 'viser', 'zmq', 'websockets', 'dex_retargeting') if m in sys.modules]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
