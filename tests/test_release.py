"""scripts/release.py on a throwaway clone: a patch release of spd-sim bumps `__version__`, builds the wheel,
passes spd-sim's isolated tests (one test file, to stay short) and creates the tag; releases without a
changelog section, or outside a dependent's declared range, are refused before anything changes.

Offline (UV_OFFLINE=1): every wheel comes from uv's cache.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
pytestmark = pytest.mark.skipif(
    shutil.which("uv") is None or shutil.which("git") is None, reason="needs uv and git"
)


def git(clone: Path, *args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=clone, check=True, capture_output=True, text=True
    ).stdout.strip()


def make_clone(tmp_path: Path) -> Path:
    clone = tmp_path / "spd"
    subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
    git(clone, "config", "user.email", "release-test@localhost")
    git(clone, "config", "user.name", "release test")
    return clone


def add_changelog_section(clone: Path, name: str, version: str) -> None:
    path = clone / "packages" / name / "CHANGELOG.md"
    text = path.read_text()
    text = text.replace(
        "## [Unreleased]\n", f"## [Unreleased]\n\n## [{version}] - 2026-12-16\n\n- A test fix.\n", 1
    )
    path.write_text(text)
    git(clone, "commit", "-q", "-m", f"{name}: changelog {version}", "--", str(path.relative_to(clone)))


def release(clone: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "VIRTUAL_ENV"}
    env["UV_OFFLINE"] = "1"
    return subprocess.run(
        [sys.executable, str(clone / "scripts" / "release.py"), *args],
        cwd=clone, env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip


def version_line(clone: Path, module: str) -> str:
    init = (clone / "packages" / module.replace("_", "-") / "src" / module / "__init__.py").read_text()
    return re.search(r'^__version__ = "([^"]+)"$', init, re.M)[1]


def test_a_patch_release_bumps_builds_tests_and_tags(tmp_path):
    clone = make_clone(tmp_path)
    before = version_line(clone, "spd_sim")
    major, minor, patch = map(int, before.split("."))
    new = f"{major}.{minor}.{patch + 1}"
    add_changelog_section(clone, "spd-sim", new)

    done = release(clone, "spd-sim", "--bump", "patch", "--tests", "tests/test_joints.py")
    assert done.returncode == 0, f"--- stdout\n{done.stdout}\n--- stderr\n{done.stderr}"

    assert version_line(clone, "spd_sim") == new
    wheel = clone / "dist" / f"spd_sim-{new}-py3-none-any.whl"
    with zipfile.ZipFile(wheel) as z:
        meta = z.read(f"spd_sim-{new}.dist-info/METADATA").decode()
    assert f"\nVersion: {new}\n" in meta
    # The dependents' wheels still admit the new spd-sim (the policy's range >=0.M,<0.(M+1)).
    with zipfile.ZipFile(next((clone / "dist").glob("spd_retarget-*.whl"))) as z:
        meta_rt = z.read(next(n for n in z.namelist() if n.endswith("METADATA"))).decode()
    assert f"Requires-Dist: spd-sim<{major}.{minor + 1},>={major}.{minor}\n" in meta_rt
    tag = f"spd-sim-v{new}"
    assert git(clone, "tag", "-l", tag) == tag
    assert git(clone, "rev-parse", f"{tag}^{{commit}}") == git(clone, "rev-parse", "HEAD")
    assert git(clone, "log", "-1", "--format=%s") == f"spd-sim: release {new}"
    assert f'__version__ = "{new}"' in git(clone, "show", f"{tag}:packages/spd-sim/src/spd_sim/__init__.py")
    assert git(clone, "status", "--porcelain", "--untracked-files=no") == ""
    assert "isolated installs: 1/1 ok" in done.stdout


def test_a_release_without_its_changelog_section_is_refused_and_changes_nothing(tmp_path):
    clone = make_clone(tmp_path)
    before, head = version_line(clone, "spd_retarget"), git(clone, "rev-parse", "HEAD")
    done = release(clone, "spd-retarget", "--bump", "patch")
    assert done.returncode == 1
    assert "CHANGELOG.md has no `## [" in done.stderr and "spd-retarget" in done.stderr
    assert version_line(clone, "spd_retarget") == before
    assert git(clone, "rev-parse", "HEAD") == head and git(clone, "tag", "-l") == ""


def test_a_breaking_release_outside_the_dependents_ranges_is_refused_and_names_them(tmp_path):
    clone = make_clone(tmp_path)
    before = version_line(clone, "spd_sim")
    major, minor, _ = map(int, before.split("."))
    new = f"{major}.{minor + 1}.0"
    add_changelog_section(clone, "spd-sim", new)
    done = release(clone, "spd-sim", "--bump", "minor")
    assert done.returncode == 1
    for dependent in (
        "spd-retarget requires spd-sim",
        "spd-data requires spd-sim",
        "spd-vr requires spd-sim",
    ):
        assert dependent in done.stderr, done.stderr
    assert version_line(clone, "spd_sim") == before
    assert git(clone, "tag", "-l") == ""


def test_an_unknown_package_is_refused_with_the_valid_names(tmp_path):
    done = release(REPO, "spd-simm", "--bump", "patch")
    assert done.returncode == 1
    assert "unknown package 'spd-simm'" in done.stderr and "spd-sim, spd-retarget" in done.stderr


@pytest.mark.parametrize(
    ("spec", "version", "admitted"),
    [
        (">=0.1,<0.2", (0, 1, 0), True),
        (">=0.1,<0.2", (0, 1, 99), True),
        (">=0.1,<0.2", (0, 2, 0), False),  # just above the range
        (">=0.1,<0.2", (0, 0, 9), False),  # just below it
        ("", (7, 0, 0), True),
        ("==0.1.3", (0, 1, 3), True),
        ("!=0.1.3", (0, 1, 3), False),
    ],
)
def test_the_range_check_admits_exactly_the_versions_inside(spec, version, admitted):
    sys.path.insert(0, str(REPO / "scripts"))
    try:
        import release as release_script
    finally:
        sys.path.pop(0)
    assert release_script.admits(spec, version) is admitted
