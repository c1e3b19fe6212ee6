"""Procedural object families (MjSpec primitives, trimesh where a convex piece is needed): one module each."""
