"""Loss curve (CSV and PNG) and the progress line of a training run."""

from __future__ import annotations

import csv
import sys
import time
from pathlib import Path

from spd_policy._errors import MissingExtraError

COLUMNS = ("step", "loss", "lr", "steps_per_s", "wall_s")


class TrainingLog:
    """Appends rows to run_dir/loss.csv, redraws run_dir/loss.png, prints progress with step rate."""

    def __init__(
        self, run_dir: str | Path, total_steps: int, start_step: int = 0, quiet: bool = False
    ) -> None:
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.run_dir / "loss.csv"
        self.png_path = self.run_dir / "loss.png"
        self.total_steps = total_steps
        self.quiet = quiet
        self._plot_note_printed = False
        self._t0 = time.perf_counter()
        self._last_t, self._last_step = self._t0, start_step
        rows = self.read() if self.csv_path.exists() else []
        rows = [r for r in rows if int(r["step"]) <= start_step]  # drop rows past a resumed step
        with self.csv_path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(COLUMNS)
            for r in rows:
                w.writerow([r[c] for c in COLUMNS])

    def read(self) -> list[dict[str, str]]:
        with self.csv_path.open() as f:
            return list(csv.DictReader(f))

    def log(self, step: int, loss: float, lr: float) -> None:
        now = time.perf_counter()
        rate = (step - self._last_step) / max(now - self._last_t, 1e-9)
        self._last_t, self._last_step = now, step
        with self.csv_path.open("a", newline="") as f:
            csv.writer(f).writerow([step, f"{loss:.6g}", f"{lr:.3g}", f"{rate:.4g}", f"{now - self._t0:.2f}"])
        if not self.quiet:
            eta_s = (self.total_steps - step) / max(rate, 1e-9)
            print(
                f"step {step:>7d}/{self.total_steps} | loss {loss:.4f} | {rate:6.2f} step/s | "
                f"eta {eta_s / 60:6.1f} min",
                file=sys.stderr,
                flush=True,
            )

    def plot(self) -> Path | None:
        """Redraw loss.png from loss.csv (None when no row yet); needs matplotlib, the `plot` extra.

        Raises MissingExtraError (an ImportError) naming spd-policy[plot] when matplotlib is missing."""
        rows = self.read()
        if not rows:
            return None
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(6, 3.5))
        ax.plot([int(r["step"]) for r in rows], [float(r["loss"]) for r in rows])
        ax.set_xlabel("step")
        ax.set_ylabel("flow-matching loss")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        fig.savefig(self.png_path, dpi=100)
        plt.close(fig)
        return self.png_path

    def plot_if_installed(self) -> Path | None:
        """`plot()` when matplotlib is installed; without the `plot` extra the run keeps loss.csv only
        (one note on stderr) and returns None."""
        try:
            return self.plot()
        except MissingExtraError as e:
            if not self._plot_note_printed:
                print(f"loss.png not drawn: {e}", file=sys.stderr, flush=True)
                self._plot_note_printed = True
            return None


def _pyplot():
    """matplotlib.pyplot on the Agg backend (files, no window)."""
    try:
        import matplotlib
    except ImportError as e:
        raise MissingExtraError("matplotlib", "plot", "the loss curve PNG") from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
