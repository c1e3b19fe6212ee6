#!/usr/bin/env python3
"""Release one SPD library: bump its version, check its changelog, build its wheel, test it alone, tag it.

    python3 scripts/release.py spd-sim --bump patch        # 0.1.0 -> 0.1.1
    python3 scripts/release.py spd-retarget 0.2.0          # an explicit version

Steps, in order; any failure stops the release, restores the version line and creates no tag:
  1. the work tree is clean (the release commit holds the bump alone);
  2. the new version is greater than the current one, and `packages/<name>/CHANGELOG.md` has a non-empty
     `## [X.Y.Z]` section for it (write it first: see RELEASING.md);
  3. the compatibility policy (RELEASING.md): every workspace package that depends on <name> declares a range
     that admits the new version -- a breaking bump (0.x minor, or major) must widen those ranges first;
  4. `__version__` in `src/<module>/__init__.py` (the one version source; hatch reads it) is rewritten;
  5. all wheels and sdists are built into --dist (`uv build --all-packages`), `<name>`'s wheel must carry
     the new version;
  6. `.ci/isolated <name>`: the wheel installs alone into a fresh venv and passes its own tests (--tests
     limits them to some test files of the package);
  7. a commit "<name>: release X.Y.Z" and an annotated tag `<name>-vX.Y.Z` (local; push it yourself).
Uses only the standard library, git and uv.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
LIBRARIES = ("spd-sim", "spd-retarget", "spd-hw", "spd-data", "spd-policy", "spd-vr")
VERSION_LINE = re.compile(r'^__version__ = "(\d+)\.(\d+)\.(\d+)"$', re.M)
SPD_DEP = re.compile(r'"(spd-[a-z]+)(?:\[[a-z,]+\])?([^"]*)"')


class ReleaseError(Exception):
    """A release step failed; the message says which and what to do."""


def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=REPO, text=True, check=False, **kw)


def init_file(name: str) -> Path:
    return REPO / "packages" / name / "src" / name.replace("-", "_") / "__init__.py"


def current_version(name: str) -> tuple[int, int, int]:
    m = VERSION_LINE.search(init_file(name).read_text())
    if not m:
        raise ReleaseError(f'{init_file(name)} has no `__version__ = "X.Y.Z"` line')
    return int(m[1]), int(m[2]), int(m[3])


def next_version(cur: tuple[int, int, int], bump: str | None, explicit: str | None) -> tuple[int, int, int]:
    if explicit:
        m = re.fullmatch(r"(\d+)\.(\d+)\.(\d+)", explicit)
        if not m:
            raise ReleaseError(f"version {explicit!r} is not X.Y.Z")
        new = (int(m[1]), int(m[2]), int(m[3]))
    elif bump == "patch":
        new = (cur[0], cur[1], cur[2] + 1)
    elif bump == "minor":
        new = (cur[0], cur[1] + 1, 0)
    elif bump == "major":
        new = (cur[0] + 1, 0, 0)
    else:
        raise ReleaseError(f"give a version X.Y.Z or --bump; valid bumps: patch, minor, major (got {bump!r})")
    if new <= cur:
        raise ReleaseError(f"new version {fmt(new)} is not greater than the current {fmt(cur)}")
    return new


def fmt(v: tuple[int, int, int]) -> str:
    return ".".join(map(str, v))


def check_changelog(name: str, version: str) -> None:
    path = REPO / "packages" / name / "CHANGELOG.md"
    if not path.exists():
        raise ReleaseError(f"{path.relative_to(REPO)} is missing; add it with a `## [{version}]` section")
    text = path.read_text()
    m = re.search(rf"^## \[{re.escape(version)}\][^\n]*\n(.*?)(?=^## |\Z)", text, re.M | re.S)
    if not m:
        raise ReleaseError(
            f"{path.relative_to(REPO)} has no `## [{version}]` section: move the Unreleased notes under "
            f"`## [{version}] - YYYY-MM-DD` and commit, then release"
        )
    if not re.search(r"^\s*[-*] \S", m[1], re.M):
        raise ReleaseError(f"the `## [{version}]` section of {path.relative_to(REPO)} lists no change")


def admits(spec: str, v: tuple[int, int, int]) -> bool:
    """Whether a PEP 440 range made of >=, >, <, <=, ==, != clauses of X[.Y[.Z]] admits version v."""
    for clause in filter(None, (c.strip() for c in spec.split(","))):
        m = re.fullmatch(r"(>=|<=|==|!=|>|<)\s*(\d+(?:\.\d+){0,2})", clause)
        if not m:
            raise ReleaseError(f"cannot read the version clause {clause!r}")
        bound = tuple(int(x) for x in m[2].split("."))
        bound = bound + (0,) * (3 - len(bound))
        ok = {
            ">=": v >= bound, "<=": v <= bound, "==": v == bound,
            "!=": v != bound, ">": v > bound, "<": v < bound,
        }[m[1]]  # fmt: skip
        if not ok:
            return False
    return True


def dependents_excluding(name: str, v: tuple[int, int, int]) -> list[str]:
    """`pkg requires name<range>` for each workspace package whose declared range leaves out version v."""
    bad = []
    for pyproject in sorted([*REPO.glob("packages/*/pyproject.toml"), REPO / "apps" / "pyproject.toml"]):
        text = pyproject.read_text()
        deps = re.search(r"^dependencies = \[(.*?)^\]", text, re.M | re.S)
        pkg = re.search(r'^name = "([^"]+)"', text, re.M)[1]
        for dep, spec in SPD_DEP.findall(deps[1] if deps else ""):
            if dep == name and not admits(spec, v):
                bad.append(f"{pkg} requires {dep}{spec or ' (no range)'}")
    return bad


def set_version(name: str, version: str) -> str:
    """Rewrite the `__version__` line; returns the file's old text (to restore on failure)."""
    path = init_file(name)
    old = path.read_text()
    path.write_text(VERSION_LINE.sub(f'__version__ = "{version}"', old, count=1))
    return old


def release(name: str, new: tuple[int, int, int], dist: Path, tests: list[str]) -> Path:
    version = fmt(new)
    tag = f"{name}-v{version}"
    status = run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True).stdout
    if status.strip():
        raise ReleaseError(f"the work tree has uncommitted changes; commit or drop them first:\n{status}")
    if run(["git", "rev-parse", "-q", "--verify", f"refs/tags/{tag}"], capture_output=True).returncode == 0:
        raise ReleaseError(f"tag {tag} exists already")
    check_changelog(name, version)
    bad = dependents_excluding(name, new)
    if bad:
        raise ReleaseError(
            f"{name} {version} is outside ranges that workspace packages declare: {'; '.join(bad)}. "
            "Under the compatibility policy (RELEASING.md) a breaking release widens those ranges first "
            "(and those packages are tested against it and released after it)."
        )
    old_init = set_version(name, version)
    try:
        print(f"[release] {name} {fmt(current_version(name))}: building wheels into {dist}", flush=True)
        if run(["uv", "build", "--all-packages", "--out-dir", str(dist), "-q"]).returncode:
            raise ReleaseError("uv build --all-packages failed")
        wheel = dist / f"{name.replace('-', '_')}-{version}-py3-none-any.whl"
        if not wheel.exists():
            raise ReleaseError(f"the build made no {wheel.name} (is the version read from __init__.py?)")
        isolated = [
            sys.executable,
            str(REPO / ".ci" / "isolated"),
            "--no-build",
            "--dist",
            str(dist),
            "--jobs",
            "1",
        ]
        if tests:
            isolated += ["--tests", *tests]
        print(f"[release] isolated install and tests of {wheel.name}", flush=True)
        if run([*isolated, "--", name]).returncode:
            raise ReleaseError(f"{name} {version} failed its isolated install or tests (.ci/isolated {name})")
        rel_init = str(init_file(name).relative_to(REPO))
        msg = f"{name}: release {version}"
        if run(["git", "commit", "-q", "-m", msg, "--", rel_init]).returncode:
            raise ReleaseError("git commit of the version bump failed")
    except BaseException:
        init_file(name).write_text(old_init)
        raise
    if run(["git", "tag", "-a", tag, "-m", msg]).returncode:
        raise ReleaseError(f"git tag {tag} failed")
    print(f"[release] tagged {tag}; wheel {wheel}. Publish with: git push origin {tag}", flush=True)
    return wheel


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("package", help=f"one of {', '.join(LIBRARIES)}")
    ap.add_argument("version", nargs="?", help="the new version X.Y.Z (or use --bump)")
    ap.add_argument(
        "--bump", choices=("patch", "minor", "major"), help="derive the new version from the current"
    )
    ap.add_argument(
        "--dist", type=Path, default=REPO / "dist", help="where wheels and sdists go (default ./dist)"
    )
    ap.add_argument("--tests", nargs="+", default=[], metavar="PATH", help="test files of the package to run")
    args = ap.parse_args(argv)
    try:
        if args.package not in LIBRARIES:
            raise ReleaseError(f"unknown package {args.package!r}; valid: {', '.join(LIBRARIES)}")
        if bool(args.version) == bool(args.bump):
            raise ReleaseError("give exactly one of a version X.Y.Z and --bump {patch,minor,major}")
        new = next_version(current_version(args.package), args.bump, args.version)
        release(args.package, new, args.dist.resolve(), args.tests)
    except ReleaseError as e:
        print(f"release failed: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
