"""The root README's install section, run as written on a throwaway clone (offline, from uv's cache).

The developer command (`uv sync`) is what `.ci/run` runs (`uv sync --frozen`); the two lab blocks (one
library from wheels, one from a git URL with a subdirectory) run here verbatim, with `SPD` pointed at the
clone, and each lab environment must then hold its library and no torch.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
README = REPO / "README.md"
pytestmark = pytest.mark.skipif(
    shutil.which("uv") is None or shutil.which("git") is None, reason="needs uv and git"
)


def install_section() -> str:
    text = README.read_text()
    m = re.search(r"^## Install\n(.*?)(?=^## )", text, re.M | re.S)
    assert m, "README.md has no `## Install` section"
    return m[1]


def bash_blocks(section: str, heading: str | None) -> list[str]:
    """The ```bash blocks of one `### heading` of the section (None: before the first ### heading)."""
    parts = re.split(r"^### (.+)$", section, flags=re.M)
    bodies = {None: parts[0], **{parts[i].strip(): parts[i + 1] for i in range(1, len(parts), 2)}}
    assert heading in bodies, f"README install section has no `### {heading}`; has {sorted(map(str, bodies))}"
    return re.findall(r"^```bash\n(.*?)^```", bodies[heading], re.M | re.S)


@pytest.fixture(scope="module")
def clone(tmp_path_factory) -> Path:
    """A clone of this repository's HEAD: what a lab checks out (its own folder, so ../spd-lab is ours)."""
    root = tmp_path_factory.mktemp("readme-install")
    subprocess.run(["git", "clone", "-q", str(REPO), str(root / "spd")], check=True)
    return root / "spd"


def run_block(block: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "UV_PROJECT_ENVIRONMENT")}
    env["UV_OFFLINE"] = "1"  # nothing downloads in tests: every wheel comes from uv's cache
    env["PATH"] = os.pathsep.join(p for p in env["PATH"].split(os.pathsep) if "/.venv/" not in p + "/")
    return subprocess.run(
        ["bash", "-euo", "pipefail", "-c", block],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def lab_packages(venv: Path) -> set[str]:
    out = subprocess.run(
        ["uv", "pip", "list", "--python", str(venv / "bin" / "python"), "--format", "freeze"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    return {line.split("==")[0].lower() for line in out.splitlines() if line}


def test_the_developer_command_is_uv_sync_and_ci_runs_it_frozen():
    blocks = bash_blocks(install_section(), None)
    assert [b.strip() for b in blocks] == ["uv sync"]
    ci = (REPO / ".ci" / "run").read_text()
    assert re.search(r"^uv sync --frozen$", ci, re.M), ".ci/run must run the README's `uv sync` (frozen)"


def test_one_library_from_wheels_installs_as_the_readme_says(clone):
    (block,) = bash_blocks(install_section(), "One library, from wheels")
    done = run_block(block, clone)
    assert done.returncode == 0, (
        f"README block failed:\n{block}\n--- stdout\n{done.stdout}\n--- stderr\n{done.stderr}"
    )
    assert re.fullmatch(r"\d+\.\d+\.\d+ \d+\.\d+\.\d+\n", done.stdout), done.stdout
    names = {p.name for p in (clone / "dist").iterdir()}
    for lib in ("spd_sim", "spd_retarget", "spd_hw", "spd_data", "spd_policy", "spd_vr"):
        assert any(n.startswith(lib + "-") and n.endswith(".whl") for n in names), f"no {lib} wheel in dist/"
        assert any(n.startswith(lib + "-") and n.endswith(".tar.gz") for n in names), (
            f"no {lib} sdist in dist/"
        )
    installed = lab_packages(clone.parent / "spd-lab")
    assert {"spd-retarget", "spd-sim", "spd-data", "mink", "mujoco", "opencv-python-headless"} <= installed
    assert "torch" not in installed and "spd-policy" not in installed and "spd-hw" not in installed


def test_one_library_from_git_with_a_subdirectory_installs_as_the_readme_says(clone):
    (block,) = bash_blocks(install_section(), "One library, from git")
    lines = block.splitlines()
    assert lines[0].startswith("SPD=git+https://"), "the block starts by naming the repository URL"
    lines[0] = f"SPD=git+file://{clone}"  # the same repository, as a lab's clone of it
    done = run_block("\n".join(lines), clone)
    assert done.returncode == 0, (
        f"README block failed:\n{block}\n--- stdout\n{done.stdout}\n--- stderr\n{done.stderr}"
    )
    assert re.fullmatch(r"\d+\.\d+\.\d+\n", done.stdout), done.stdout
    installed = lab_packages(clone.parent / "spd-lab-git")
    assert {"spd-retarget", "spd-sim", "mink", "mujoco"} <= installed
    assert "torch" not in installed and "spd-data" not in installed
