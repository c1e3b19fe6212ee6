"""Finding a library's entry point, with an error that names what is missing when it is not there.

The `spd` command composes six libraries that grow independently. A subcommand whose library part has not
landed must say so plainly (which package, which module and attribute it looks for) instead of failing with
an ImportError deep inside; `entry_point` gives that error.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


class MissingLibraryPart(LookupError):
    """A library does not (yet) provide what a subcommand needs."""

    def __init__(self, package: str, module: str, attr: str, purpose: str):
        self.package, self.module, self.attr = package, module, attr
        super().__init__(
            f"{package} does not provide `{module}.{attr}` ({purpose}); "
            f"this checkout's {package} has no such entry point yet"
        )

    def __str__(self) -> str:  # LookupError subclasses of KeyError would repr(); keep it readable
        return str(self.args[0])


def entry_point(package: str, candidates: list[tuple[str, str]], purpose: str) -> Callable[..., Any]:
    """The first `module.attr` of `candidates` that imports; else MissingLibraryPart naming the first one.

    Import errors of a module that exists but fails to import for another reason propagate unchanged.
    """
    for module_name, attr in candidates:
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as e:
            if e.name is not None and (module_name == e.name or module_name.startswith(e.name + ".")):
                continue
            raise
        fn = getattr(module, attr, None)
        if fn is not None:
            return fn
    module_name, attr = candidates[0]
    raise MissingLibraryPart(package, module_name, attr, purpose)
