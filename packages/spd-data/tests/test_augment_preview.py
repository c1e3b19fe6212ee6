import struct
import zlib

import numpy as np
import pytest

pytest.importorskip("torch", reason="the augmentation preview needs the torch extra: spd-data[torch]")

from spd_data._augment_preview import COLUMNS, GAP_PX, TITLE_PX, preview_augmentations, write_png


def _read_png(path) -> np.ndarray:
    """(H, W, 3) of an 8-bit RGB PNG with filter 0 rows (what write_png writes), independently of it."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        assert zlib.crc32(kind + body) == struct.unpack(">I", data[pos + 8 + n : pos + 12 + n])[0]
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = size
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + 3 * w)
    assert (raw[:, 0] == 0).all()
    return raw[:, 1:].reshape(h, w, 3)


def test_write_png_round_trips_pixels(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (7, 5, 3), dtype=np.uint8)
    np.testing.assert_array_equal(_read_png(write_png(tmp_path / "x.png", img)), img)


def test_the_preview_grid_shows_each_augmentation_of_each_sample(sim_dataset, tmp_path):
    png = preview_augmentations(sim_dataset, tmp_path / "p.png", samples=2, seed=3)
    grid = _read_png(png)
    cell_w, cell_h = 3 * 224, 168
    assert grid.shape == (
        TITLE_PX + 2 * cell_h + GAP_PX,
        len(COLUMNS) * cell_w + (len(COLUMNS) - 1) * GAP_PX,
        3,
    )
    row0 = grid[TITLE_PX : TITLE_PX + cell_h]
    cells = [row0[:, j * (cell_w + GAP_PX) : j * (cell_w + GAP_PX) + cell_w] for j in range(len(COLUMNS))]
    original, tint, background, mirror = cells[:4]
    assert 0 < (tint != original).mean() < 0.2  # only the object's pixels change colour
    assert (background != original).mean() > 0.2  # background and table get textures
    top = slice(0, 224)
    left, right = slice(224, 448), slice(448, 672)
    np.testing.assert_array_equal(mirror[:, top], original[:, top][:, ::-1])  # top camera flipped
    np.testing.assert_array_equal(mirror[:, left], original[:, right][:, ::-1])  # wrists swapped
