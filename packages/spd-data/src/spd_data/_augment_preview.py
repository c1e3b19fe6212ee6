"""A PNG grid of training samples before and after the training augmentations (`spd data preview-augment`).

Each row is one image step of one loaded window (drawn by the loader's seeded sampler); each column is that
step as the policy receives it: the original, then each augmentation alone (tint, background, mirror, each
with probability 1), then one draw of the training mix (`augment_batch` with the trainer's probabilities,
default 0.5 each). A cell holds the K cameras side by side in the batch's camera order (`CAMERA_NAMES`):
after the mirror, the left-wrist slot holds the flipped right-wrist image, exactly as the model sees it.
The pixels are the batch's (168 x 224 per camera) before the encoder's own crop.

The PNG is written by this module (zlib, no image library); the column titles are drawn with OpenCV when it
is installed (the `jpeg` extra) and left out otherwise.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from spd_data._errors import DatasetError

COLUMNS = ("original", "tint", "background", "mirror", "training mix")
"""Column titles of the grid, left to right."""
DEFAULT_PROBABILITIES = {"tint": 0.5, "background": 0.5, "mirror": 0.5}
"""The training mix of the last column: spd-policy's `AugmentConfig` defaults."""
GAP_PX = 4
TITLE_PX = 22


def write_png(path: str | os.PathLike, rgb: np.ndarray) -> Path:
    """Write (H, W, 3) uint8 RGB as an 8-bit PNG (zlib level 6); returns the path."""
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, c = rgb.shape
    if c != 3:
        raise ValueError(f"write_png needs (H, W, 3) RGB, got shape {rgb.shape}")
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))  # filter type 0 per row

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
    png += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)
    return path


def _title_strip(width: int, cell_w: int) -> np.ndarray:
    strip = np.full((TITLE_PX, width, 3), 255, np.uint8)
    try:
        import cv2
    except ImportError:
        return strip
    for j, name in enumerate(COLUMNS):
        x = j * (cell_w + GAP_PX) + 6
        cv2.putText(strip, name, (x, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return strip


def preview_augmentations(
    dataset: str | os.PathLike,
    out_png: str | os.PathLike,
    *,
    samples: int = 4,
    seed: int = 0,
    probabilities: dict[str, float] | None = None,
    window_steps: int = 64,
) -> Path:
    """Write the grid (see the module docstring) for `samples` windows of `dataset`; returns the PNG path.

    Each row shows image step 1 of its window (its second image). Needs the `torch` extra and a rendered
    dataset with instance masks for the tint and background columns to differ from the original."""
    import torch

    from spd_data._augment import augment_batch
    from spd_data._loader import LoaderConfig, make_loader

    cfg = LoaderConfig(
        window_steps=window_steps,
        batch_size=samples,
        num_workers=0,
        samples_per_epoch=samples,
        seed=seed,
        load_masks=True,
        pin_memory=False,
    )
    batch = next(iter(make_loader(dataset, cfg)))
    if not bool(batch["has_masks"].any()):
        raise DatasetError(
            f"{dataset}: no episode in the sample has instance masks (real-robot data): only the mirror "
            "applies; render a sim dataset to preview tint and background"
        )
    g = torch.Generator().manual_seed(seed)
    variants = [batch]
    for name in ("tint", "background", "mirror"):
        variants.append(augment_batch(batch, g, {name: 1.0})[0])
    variants.append(augment_batch(batch, g, probabilities or DEFAULT_PROBABILITIES)[0])
    step = min(1, batch["images"].shape[1] - 1)
    rows = []
    for b in range(batch["images"].shape[0]):
        cells = []
        for v in variants:
            cams = v["images"][b, step].permute(0, 2, 3, 1).numpy()  # (K, H, W, 3)
            cells.append(np.concatenate(list(cams), axis=1))
        gap = np.full((cells[0].shape[0], GAP_PX, 3), 255, np.uint8)
        rows.append(np.concatenate([x for c in cells for x in (c, gap)][:-1], axis=1))
    hgap = np.full((GAP_PX, rows[0].shape[1], 3), 255, np.uint8)
    grid = np.concatenate([x for r in rows for x in (r, hgap)][:-1], axis=0)
    grid = np.concatenate([_title_strip(grid.shape[1], cells[0].shape[1]), grid], axis=0)
    return write_png(out_png, grid)
