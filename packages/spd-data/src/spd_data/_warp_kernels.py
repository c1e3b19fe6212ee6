"""Warp kernels of the batch renderer (imported only when `warp` is installed: the `render` extra).

`pack_camera` turns one camera's render output, still on the device, into what the dataset stores: RGB
float [0, 1] -> uint8 (round half up, as `np.clip(x * 255 + 0.5, 0, 255).astype(np.uint8)`), and the
segmentation's (object id, object type) pairs -> int16 instance ids through `lut` (`lut[geom + 1]`, `lut[0]`
= background), so only 4 bytes per pixel cross to the host instead of 20 and no per-pixel work runs there.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def pack_camera(
    rgb: wp.array3d(dtype=wp.vec3f),
    seg: wp.array3d(dtype=wp.vec2i),
    lut: wp.array(dtype=wp.int16),
    geom_type: int,
    rgb_u8: wp.array4d(dtype=wp.uint8),
    mask: wp.array3d(dtype=wp.int16),
):
    """(world, row, col): rgb (nworld, H, W) vec3f, seg (nworld, H, W) vec2i -> rgb_u8 (nworld, H, W, 3), mask."""
    w, y, x = wp.tid()
    c = rgb[w, y, x]
    for ch in range(3):
        v = wp.clamp(c[ch] * 255.0 + 0.5, 0.0, 255.0)
        rgb_u8[w, y, x, ch] = wp.uint8(wp.int32(v))
    s = seg[w, y, x]
    m = lut[0]
    if s[1] == geom_type:
        m = lut[s[0] + 1]
    mask[w, y, x] = m
