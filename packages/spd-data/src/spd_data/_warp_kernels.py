"""Warp kernels of the batch renderer (imported only when `warp` is installed: the `render` extra).

`pack_frames` turns the render context's raw buffers, still on the device, into what the dataset stores, for
every camera in one launch: the packed pixels (uint32, B | G << 8 | R << 16) -> uint8 RGB, and the
segmentation's (object id, object type) pairs -> int16 instance ids through `lut` (`lut[geom + 1]`, `lut[0]`
= background). It writes the final (world, camera, H, W[, 3]) layout, so the host copies two contiguous
blocks back (5 bytes per pixel) and does no per-pixel or per-camera work.

`pack_camera` is the conversion it replaced (one camera, from `mujoco_warp.get_rgb` floats and
`get_segmentation` pairs): the renderer's `reference` path, kept to check `pack_frames` against.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def pack_frames(
    rgb_data: wp.array2d(dtype=wp.uint32),
    seg_data: wp.array2d(dtype=wp.vec2i),
    rgb_adr: wp.array(dtype=int),
    seg_adr: wp.array(dtype=int),
    lut: wp.array(dtype=wp.int16),
    geom_type: int,
    rgb_u8: wp.array3d(dtype=wp.uint8),
    mask: wp.array3d(dtype=wp.int16),
):
    """(world, camera, pixel): rgb_data/seg_data (nworld, all cameras' pixels) -> rgb_u8 (nworld, K, H*W*3),
    mask (nworld, K, H*W); pixel = row * W + col, as `mujoco_warp.get_rgb` lays it out."""
    w, k, p = wp.tid()
    v = rgb_data[w, rgb_adr[k] + p]
    rgb_u8[w, k, 3 * p + 0] = wp.uint8((v >> wp.uint32(16)) & wp.uint32(0xFF))
    rgb_u8[w, k, 3 * p + 1] = wp.uint8((v >> wp.uint32(8)) & wp.uint32(0xFF))
    rgb_u8[w, k, 3 * p + 2] = wp.uint8(v & wp.uint32(0xFF))
    s = seg_data[w, seg_adr[k] + p]
    m = lut[0]
    if s[1] == geom_type:
        m = lut[s[0] + 1]
    mask[w, k, p] = m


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
