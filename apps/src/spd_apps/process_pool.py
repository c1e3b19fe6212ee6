"""Independent jobs side by side in processes, their printed lines shown by the parent: `spd experiment
--workers N` runs its collection and training stages this way.

    for j, result, wall_s in run_in_processes([partial(collect, "a"), partial(collect, "b")], workers=2,
                                              labels=["collect-a", "collect-b"]):
        ...   # j: the job's index; yielded as each job finishes (in order when workers is 1)

Processes are started with the spawn context (no forked CUDA, OpenGL or thread state; each child imports
what its job needs, and MUJOCO_GL, OMP_NUM_THREADS and the rest of the environment are inherited). A
child's stdout goes back to the parent line by line through a queue and is logged there, prefixed with the
job's label; its stderr (warnings, tracebacks) stays the terminal's. One job, or `workers` 1, runs in
this process, one job after the other: the serial behaviour, unchanged.

`parse_workers` is the `--workers` value: a count, or `auto` / 0 for every core of this process's
affinity mask (`cpu_count`).
"""

from __future__ import annotations

import io
import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any


def cpu_count() -> int:
    """Cores this process may run on (its affinity mask: a container's or `taskset`'s share), at least 1."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def parse_workers(value: str | int) -> int:
    """`--workers`: a positive count, or `auto` / `0` for `cpu_count()`. Anything else raises ValueError
    naming the valid values (argparse shows it as a usage error)."""
    text = str(value).strip().lower()
    if text in ("auto", "0"):
        return cpu_count()
    try:
        n = int(text)
    except ValueError:
        n = -1
    if n < 1:
        raise ValueError(
            f"--workers must be a positive number of processes, or 'auto' / 0 for all {cpu_count()} cores "
            f"of this machine's affinity mask; got {value!r}"
        )
    return n


class _LinesToQueue(io.TextIOBase):
    """A child's sys.stdout: complete lines go to the parent's queue as (job index, line); a job's end
    as (job index, None), after its last line."""

    def __init__(self, queue: Any):
        self.queue = queue
        self.job = -1
        self._partial = ""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        lines = (self._partial + text).split("\n")
        self._partial = lines.pop()
        for line in lines:
            self.queue.put((self.job, line))
        return len(text)

    def flush(self) -> None:
        if self._partial:
            self.queue.put((self.job, self._partial))
            self._partial = ""


def _start_child(queue: Any) -> None:
    sys.stdout = _LinesToQueue(queue)


def _run_job(j: int, fn: Callable[[], Any]) -> tuple[Any, float]:
    out = sys.stdout
    if isinstance(out, _LinesToQueue):
        out.job = j
    t0 = time.perf_counter()
    try:
        return fn(), time.perf_counter() - t0
    finally:
        out.flush()
        if isinstance(out, _LinesToQueue):
            out.queue.put((j, None))


def run_in_processes(
    fns: list[Callable[[], Any]],
    workers: int,
    *,
    labels: list[str] | None = None,
    log: Callable[[str], None] = print,
    on_start: Callable[[int], None] | None = None,
) -> Iterator[tuple[int, Any, float]]:
    """Run the zero-argument callables `fns` (each must pickle: a module-level function or a
    `functools.partial` of one) in up to `workers` processes; yields (index, result, wall s) as each
    finishes. `on_start(j)` is called as job j starts (in the pool: as it is handed over). A failed job
    lets the running ones finish (their results are yielded), queued ones are dropped, then its error
    is raised."""
    labels = list(labels) if labels is not None else [f"job {j}" for j in range(len(fns))]
    if workers <= 1 or len(fns) <= 1:
        for j, fn in enumerate(fns):
            if on_start is not None:
                on_start(j)
            t0 = time.perf_counter()
            result = fn()
            yield j, result, time.perf_counter() - t0
        return
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    ended = [threading.Event() for _ in fns]  # job j's last line has been logged

    def forward() -> None:
        while (item := queue.get()) is not None:
            j, line = item
            if line is None:
                ended[j].set()
            elif line.strip():
                log(f"      {labels[j]} | {line.strip()}")

    printer = threading.Thread(target=forward, daemon=True)
    printer.start()
    error: BaseException | None = None
    try:
        with ProcessPoolExecutor(
            min(workers, len(fns)), mp_context=ctx, initializer=_start_child, initargs=(queue,)
        ) as pool:
            pending: dict[Future, int] = {}
            for j, fn in enumerate(fns):
                if on_start is not None:
                    on_start(j)
                pending[pool.submit(_run_job, j, fn)] = j
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    j = pending.pop(future)
                    if future.cancelled():
                        continue
                    ended[j].wait(timeout=5.0)  # its printed lines first, then its result
                    try:
                        result, wall_s = future.result()
                    except BaseException as e:
                        if error is None:
                            error = e
                            for f in pending:
                                f.cancel()
                        continue
                    yield j, result, wall_s
    finally:
        queue.put(None)
        printer.join(timeout=10)
        queue.close()
    if error is not None:
        raise error
