"""The training batch: the one mapping of named tensors that spd-data produces and spd-policy consumes.

Shapes use B = batch, T = timesteps in the window (256 at 30 Hz), S = image steps (T // 8, one every
8th timestep, the first at step 0), K = cameras (3, in :data:`CAMERA_NAMES` order), D = joints (56:
left arm 6, left hand 22, right arm 6, right hand 22, the order spd-sim defines), P = encoder patches
per frame, E = encoder feature width.

| field              | shape                    | dtype                     | meaning |
| ------------------ | ------------------------ | ------------------------- | ------- |
| `proprio`          | (B, T, 56)               | float32                   | measured joint positions at step t, normalised (zero mean, unit std per joint) |
| `prev_action`      | (B, T, 56)               | float32                   | the action commanded at step t-1, normalised; zeros at an episode's first step |
| `actions`          | (B, T, 56)               | float32                   | the action commanded at step t, normalised: the flow-matching targets |
| `timestamps_s`     | (B, T)                   | float32                   | time of step t in seconds (monotonic; any origin, only differences matter) |
| `valid`            | (B, T)                   | bool                      | step t holds real data (False for padding past an episode's end) |
| `image_step_index` | (S,) or (B, S)           | int64                     | the timestep of image s; must equal `s * 8` |
| `images`           | (B, S, K, 3, 168, 224)   | uint8                     | RGB frames, channels first, H=168, W=224 (optional if `image_features`) |
| `image_features`   | (B, S, K, P, E)          | float16/bfloat16/float32  | cached frozen-encoder patch features (optional if `images`) |

The action chunk of image step s covers timesteps `8s ... 8s + chunk_size - 1`; targets past T or with
`valid == False` are left out of the loss. `actions[:, t]` and `prev_action[:, t + 1]` hold the same
command for steps inside one episode.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import torch

from spd_policy._errors import PolicyBatchError

JOINT_DIM = 56
"""Width of the joint vector (left arm 6, left hand 22, right arm 6, right hand 22; order from spd-sim)."""
CAMERA_NAMES = ("top", "left_wrist", "right_wrist")
"""Camera order of the K axis."""
IMAGE_HW = (168, 224)
"""Image height and width in pixels (the renderer's 224 x 168, W x H)."""
CONTROL_RATE_HZ = 30.0
"""Training grid rate."""
IMAGE_EVERY_STEPS = 8
"""One image (and one action chunk) every this many timesteps."""

_FEATURE_DTYPES = (torch.float16, torch.bfloat16, torch.float32)


@dataclasses.dataclass
class PolicyBatch:
    """One training batch; see the module docstring for the table of fields, shapes and dtypes."""

    proprio: torch.Tensor
    """(B, T, 56) float32, normalised joint positions."""
    prev_action: torch.Tensor
    """(B, T, 56) float32, normalised action of step t-1."""
    actions: torch.Tensor
    """(B, T, 56) float32, normalised action of step t (targets)."""
    timestamps_s: torch.Tensor
    """(B, T) float32 seconds."""
    valid: torch.Tensor
    """(B, T) bool."""
    image_step_index: torch.Tensor
    """(S,) or (B, S) int64, equal to s * image_every_steps."""
    images: torch.Tensor | None = None
    """(B, S, K, 3, H, W) uint8 RGB."""
    image_features: torch.Tensor | None = None
    """(B, S, K, P, E) float16/bfloat16/float32 cached encoder patch features."""

    FIELDS = (
        "proprio",
        "prev_action",
        "actions",
        "timestamps_s",
        "valid",
        "image_step_index",
        "images",
        "image_features",
    )

    @classmethod
    def spec(
        cls,
        batch_size: int | str = "B",
        n_steps: int = 256,
        image_every_steps: int = IMAGE_EVERY_STEPS,
        n_cameras: int = len(CAMERA_NAMES),
        image_hw: tuple[int, int] = IMAGE_HW,
    ) -> dict[str, dict]:
        """The layout as data, for cross-package tests: field -> {"shape", "dtypes", "required"}.

        `image_features` has symbolic P, E; `images` and `image_features` are each optional, one is needed.
        """
        B, T, S, K, D = batch_size, n_steps, n_steps // image_every_steps, n_cameras, JOINT_DIM
        return {
            "proprio": {"shape": (B, T, D), "dtypes": ("float32",), "required": True},
            "prev_action": {"shape": (B, T, D), "dtypes": ("float32",), "required": True},
            "actions": {"shape": (B, T, D), "dtypes": ("float32",), "required": True},
            "timestamps_s": {"shape": (B, T), "dtypes": ("float32", "float64"), "required": True},
            "valid": {"shape": (B, T), "dtypes": ("bool",), "required": True},
            "image_step_index": {"shape": (B, S), "dtypes": ("int64",), "required": True},
            "images": {"shape": (B, S, K, 3, *image_hw), "dtypes": ("uint8",), "required": False},
            "image_features": {
                "shape": (B, S, K, "P", "E"),
                "dtypes": ("float16", "bfloat16", "float32"),
                "required": False,
            },
        }

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any]) -> PolicyBatch:
        """Build from spd-data's mapping of named tensors (numpy arrays are converted); extra keys are ignored."""
        required = [f for f in cls.FIELDS if f not in ("images", "image_features")]
        missing = [f for f in required if f not in mapping]
        if missing:
            raise PolicyBatchError(
                f"batch mapping lacks field(s) {missing}; required: {required}, "
                f"plus one of 'images' or 'image_features'; got keys {sorted(mapping)}"
            )
        values = {}
        for f in cls.FIELDS:
            v = mapping.get(f)
            if v is not None and not isinstance(v, torch.Tensor):
                v = torch.as_tensor(v)
            values[f] = v
        return cls(**values)

    def to_mapping(self) -> dict[str, torch.Tensor]:
        """The plain mapping form (fields that are None are left out)."""
        return {f: getattr(self, f) for f in self.FIELDS if getattr(self, f) is not None}

    def to(self, device: torch.device | str, non_blocking: bool = False) -> PolicyBatch:
        """Move every tensor to `device`."""
        return PolicyBatch(
            **{
                f: (
                    None
                    if getattr(self, f) is None
                    else getattr(self, f).to(device, non_blocking=non_blocking)
                )
                for f in self.FIELDS
            }
        )

    @property
    def batch_size(self) -> int:
        return int(self.proprio.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.proprio.shape[1])

    def validate(
        self,
        *,
        joint_dim: int = JOINT_DIM,
        n_cameras: int = len(CAMERA_NAMES),
        image_hw: tuple[int, int] = IMAGE_HW,
        image_every_steps: int = IMAGE_EVERY_STEPS,
        n_steps: int | None = None,
        feature_shape: tuple[int, int] | None = None,
    ) -> PolicyBatch:
        """Check every field's shape and dtype; raise :class:`PolicyBatchError` naming the field. Returns self."""
        if not isinstance(self.proprio, torch.Tensor) or self.proprio.ndim != 3:
            _fail("proprio", self.proprio, f"(B, T, {joint_dim})", torch.float32)
        B, T = self.proprio.shape[:2]
        if n_steps is not None and n_steps != T:
            raise PolicyBatchError(f"field 'proprio' has T={T} timesteps but the model expects T={n_steps}")
        if T % image_every_steps:
            raise PolicyBatchError(
                f"field 'proprio' has T={T} timesteps, not a multiple of image_every_steps={image_every_steps}"
            )
        S = T // image_every_steps
        for name in ("proprio", "prev_action", "actions"):
            _check(name, getattr(self, name), (B, T, joint_dim), (torch.float32,))
        _check("timestamps_s", self.timestamps_s, (B, T), (torch.float32, torch.float64))
        _check("valid", self.valid, (B, T), (torch.bool,))
        idx = self.image_step_index
        if not isinstance(idx, torch.Tensor) or idx.shape not in ((S,), (B, S)) or idx.dtype != torch.int64:
            _fail("image_step_index", idx, f"({S},) or ({B}, {S})", torch.int64)
        expected = torch.arange(S, device=idx.device) * image_every_steps
        if not bool((idx == expected).all()):
            raise PolicyBatchError(
                f"field 'image_step_index' must equal s * {image_every_steps} (images at steps 0, "
                f"{image_every_steps}, ...); got {idx.flatten()[:8].tolist()}..."
            )
        if self.images is None and self.image_features is None:
            raise PolicyBatchError("batch has neither 'images' nor 'image_features'; give one of them")
        if self.images is not None:
            _check("images", self.images, (B, S, n_cameras, 3, *image_hw), (torch.uint8,))
        if self.image_features is not None:
            f = self.image_features
            if not isinstance(f, torch.Tensor) or f.ndim != 5 or tuple(f.shape[:3]) != (B, S, n_cameras):
                _fail("image_features", f, f"({B}, {S}, {n_cameras}, P, E)", torch.bfloat16)
            if feature_shape is not None and tuple(f.shape[3:]) != tuple(feature_shape):
                _fail("image_features", f, f"({B}, {S}, {n_cameras}, {feature_shape[0]}, {feature_shape[1]})")
            if f.dtype not in _FEATURE_DTYPES:
                _fail("image_features", f, "(B, S, K, P, E)", _FEATURE_DTYPES)
        return self


def _describe(value: object) -> str:
    if isinstance(value, torch.Tensor):
        return f"shape {tuple(value.shape)} dtype {value.dtype}"
    return f"a {type(value).__name__}"


def _fail(name: str, value: object, shape: str, dtype: object = None) -> None:
    want = f"shape {shape}" + (f" dtype {dtype}" if dtype is not None else "")
    raise PolicyBatchError(f"field '{name}' must have {want}; got {_describe(value)}")


def _check(name: str, value: object, shape: tuple[int, ...], dtypes: tuple[torch.dtype, ...]) -> None:
    if not isinstance(value, torch.Tensor) or tuple(value.shape) != tuple(shape) or value.dtype not in dtypes:
        _fail(name, value, str(tuple(shape)), dtypes[0] if len(dtypes) == 1 else dtypes)
