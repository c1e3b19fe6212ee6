"""Each library's API is what its `__init__.py` re-exports, and nothing else crosses a package boundary.

Two rules, checked by walking the source with `ast` (no imports of the code under test are needed to find the
imports, but the packages are imported to read their `__all__`):

1. An import of another spd package names only public things: every module on the path is public (no `_`
   component) and listed in its parent's `__all__`, and every imported name is in that module's `__all__`. The
   same holds for attribute chains off an imported package (`spd_sim._robot.X` from outside spd-sim fails).
   A package's own code and its own tests may use its private modules.
2. Each package README starts with an "## API" section whose table names exactly the package's `__all__`.
"""

from __future__ import annotations

import ast
import importlib
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("spd_sim", "spd_retarget", "spd_hw", "spd_data", "spd_policy", "spd_vr")


def _owner(path: Path) -> str | None:
    """The spd package a source file belongs to (its private modules are its own), or None (apps, root tests)."""
    parts = path.relative_to(ROOT).parts
    if parts[0] == "packages":
        return "spd_" + parts[1].removeprefix("spd-")
    return None


def _sources() -> list[Path]:
    roots = [ROOT / "apps", ROOT / "tests", *sorted((ROOT / "packages").glob("spd-*"))]
    skip = {".venv", "node_modules", "__pycache__", "build", "dist"}
    return sorted(p for r in roots for p in r.rglob("*.py") if not skip.intersection(p.parts))


@dataclass(frozen=True)
class Violation:
    path: str
    line: int
    what: str

    def __str__(self) -> str:
        return f"{self.path}:{self.line}: {self.what}"


def _public_all(module_name: str) -> set[str] | None:
    """The module's `__all__`, or None when it has none (then nothing in it is public API)."""
    module = importlib.import_module(module_name)
    names = getattr(module, "__all__", None)
    return set(names) if names is not None else None


def _check_module_path(dotted: str) -> str | None:
    """Why importing `dotted` (an spd package or a path below one) from outside breaks the rule, or None."""
    parts = dotted.split(".")
    for i in range(1, len(parts)):
        parent, child = ".".join(parts[:i]), parts[i]
        if child.startswith("_"):
            return f"{dotted}: {child} is private to {parts[0]}"
        exported = _public_all(parent)
        if exported is None or child not in exported:
            return f"{dotted}: {child} is not in {parent}.__all__"
    return None


def _check_names(module_name: str, names: list[str]) -> list[str]:
    exported = _public_all(module_name)
    if exported is None:
        return [f"{module_name} has no __all__ (imported: {', '.join(names)})"]
    return [
        f"{module_name}.{n} is not public (not in {module_name}.__all__)" for n in names if n not in exported
    ]


def violations_in(path: Path, source: str | None = None) -> list[Violation]:
    """Every cross-package import or attribute in `path` that reaches past another package's front door."""
    owner = _owner(path)
    tree = ast.parse(source if source is not None else path.read_text(), filename=str(path))
    rel = str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)
    out: list[Violation] = []
    aliases: dict[str, str] = {}  # local name -> the spd module it is bound to

    def foreign(module: str) -> bool:
        top = module.split(".")[0]
        return top in PACKAGES and top != owner

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and foreign(node.module):
            if why := _check_module_path(node.module):
                out.append(Violation(rel, node.lineno, why))
                continue
            out += [
                Violation(rel, node.lineno, w)
                for w in _check_names(node.module, [a.name for a in node.names])
            ]
            for a in node.names:  # a namespace re-exported by name (`from spd_sim import tasks`)
                obj = getattr(importlib.import_module(node.module), a.name, None)
                if isinstance(obj, type(ast)):
                    aliases[a.asname or a.name] = obj.__name__
        elif isinstance(node, ast.Import):
            for a in node.names:
                if foreign(a.name):
                    if why := _check_module_path(a.name):
                        out.append(Violation(rel, node.lineno, why))
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else a.name.split(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases:
            module = aliases[node.value.id]
            exported = _public_all(module)
            if not node.attr.startswith("__") and (exported is None or node.attr not in exported):
                out.append(Violation(rel, node.lineno, f"{module}.{node.attr} is not in {module}.__all__"))
    return out


def test_no_import_reaches_past_another_packages_front_door():
    found = [v for path in _sources() for v in violations_in(path)]
    assert not found, "imports of non-public names across packages:\n" + "\n".join(map(str, found))


@pytest.mark.parametrize(
    "source, bad",
    [
        ("from spd_sim._robot import RobotConfig", True),  # private module
        ("from spd_sim import RobotConfig", False),
        ("from spd_sim import NoSuchName", True),  # not exported
        ("from spd_sim.rates import SIM_HZ", False),  # a public namespace listed in __all__
        ("import spd_sim\nspd_sim._robot", True),  # attribute past the front door
        ("import spd_sim\nspd_sim.RobotConfig", False),
        ("import spd_sim._robot", True),
    ],
)
def test_the_import_rule_catches_private_and_unexported_names(source, bad):
    path = ROOT / "apps" / "src" / "spd_apps" / "_probe.py"  # an apps file: every spd package is foreign
    assert bool(violations_in(path, source)) is bad


def test_a_package_may_use_its_own_private_modules():
    path = ROOT / "packages" / "spd-sim" / "src" / "spd_sim" / "_probe.py"
    assert violations_in(path, "from spd_sim._robot import RobotConfig") == []


def api_table_names(readme: str) -> list[str]:
    """The names in the first column of the README's "## API" table (which must be its first section)."""
    sections = re.split(r"^## ", readme, flags=re.M)
    if len(sections) < 2 or not sections[1].startswith("API"):
        raise AssertionError('the README\'s first "## " section must be "## API"')
    names: list[str] = []
    for line in sections[1].splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if not line.lstrip().startswith("|") or set(cells[0]) <= set("-: ") or cells[0].lower() == "name":
            continue
        for code in re.findall(r"`([^`]+)`", cells[0]):
            names.append(code.split("(")[0].split(".")[-1].strip())
    return names


@pytest.mark.parametrize("package", PACKAGES)
def test_each_readme_api_table_names_exactly_the_exported_names(package):
    readme = (ROOT / "packages" / package.replace("_", "-") / "README.md").read_text()
    listed = api_table_names(readme)
    exported = _public_all(package)
    assert exported is not None, f"{package} has no __all__"
    exported.discard("__version__")
    assert len(listed) == len(set(listed)), (
        f"names listed twice: {sorted(n for n in listed if listed.count(n) > 1)}"
    )
    assert set(listed) == exported, (
        f"{package} README API table vs __all__: missing {sorted(exported - set(listed))}, "
        f"not exported {sorted(set(listed) - exported)}"
    )


def test_the_api_table_parser_reads_names_and_requires_the_section_first():
    text = "# pkg\n\nintro\n\n## API\n\n| name | what |\n| --- | --- |\n| `a`, `pkg.b(x)` | c |\n\n## More\n"
    assert api_table_names(text) == ["a", "b"]
    with pytest.raises(AssertionError, match="first"):
        api_table_names("# pkg\n\n## Usage\n\n## API\n")
