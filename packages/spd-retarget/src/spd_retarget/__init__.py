"""spd_retarget: see this package's README.md."""

__version__ = "0.1.0"

__all__ = ["__version__"]
