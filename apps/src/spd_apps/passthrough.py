"""Subcommands that hand their whole argument list to a library's `main(argv)` (collect, teleop, data stats).

`spd collect --help` then shows the library's own help; when the library part is missing, the command's
help and a `MissingLibraryPart` error naming the module it looks for.
"""

from __future__ import annotations

from collections.abc import Callable

from spd_apps.library_entry import entry_point


def run_passthrough(package: str, candidates: list[tuple[str, str]], purpose: str, argv: list[str]) -> int:
    main: Callable = entry_point(package, candidates, purpose)
    result = main(list(argv))
    return result if isinstance(result, int) else 0
