"""spd_policy: the causal flow-matching transformer, its training and its rolling-KV-cache inference.

See this package's README.md for the batch layout, the model and the benchmark notes. The policy server
(`spd_policy._serving`, the `serve` extra) is not imported here.
"""

from spd_policy._batch import CAMERA_NAMES as CAMERA_NAMES
from spd_policy._batch import CONTROL_RATE_HZ as CONTROL_RATE_HZ
from spd_policy._batch import IMAGE_EVERY_STEPS as IMAGE_EVERY_STEPS
from spd_policy._batch import IMAGE_HW as IMAGE_HW
from spd_policy._batch import JOINT_DIM as JOINT_DIM
from spd_policy._batch import PolicyBatch as PolicyBatch
from spd_policy._checkpoint import load_model_weights as load_model_weights
from spd_policy._checkpoint import load_normalization as load_normalization
from spd_policy._checkpoint import load_policy as load_policy
from spd_policy._checkpoint import resolve_checkpoint as resolve_checkpoint
from spd_policy._checkpoint import save_checkpoint as save_checkpoint
from spd_policy._ema import Ema as Ema
from spd_policy._ema import ema_decay as ema_decay
from spd_policy._errors import CheckpointError as CheckpointError
from spd_policy._errors import InvalidConfigError as InvalidConfigError
from spd_policy._errors import InvalidInputError as InvalidInputError
from spd_policy._errors import MissingExtraError as MissingExtraError
from spd_policy._errors import PolicyBatchError as PolicyBatchError
from spd_policy._errors import PolicyServerError as PolicyServerError
from spd_policy._errors import SpdPolicyError as SpdPolicyError
from spd_policy._errors import UnknownChoiceError as UnknownChoiceError
from spd_policy._errors import WeightLoadingError as WeightLoadingError
from spd_policy._inference import InferenceEngine as InferenceEngine
from spd_policy._model import Policy as Policy
from spd_policy._model import PolicyConfig as PolicyConfig
from spd_policy._model import count_parameters as count_parameters
from spd_policy._normalization import NORM_STATS_JSON as NORM_STATS_JSON
from spd_policy._normalization import Normalization as Normalization
from spd_policy._optim import OptimConfig as OptimConfig
from spd_policy._optim import build_optimizers as build_optimizers
from spd_policy._optim import split_parameters as split_parameters
from spd_policy._runtime import PolicyRuntime as PolicyRuntime
from spd_policy._serving import PolicyServer as PolicyServer
from spd_policy._serving import RemotePolicy as RemotePolicy
from spd_policy._serving import serve as serve
from spd_policy._synthetic import SyntheticTask as SyntheticTask
from spd_policy._vision import VisionConfig as VisionConfig
from spd_policy._vision import build_encoder as build_encoder
from spd_policy._vision import load_dinov3_weights as load_dinov3_weights

__version__ = "0.1.0"


_LAZY_TRAINING = {
    "AugmentConfig": "AugmentConfig",
    "TrainConfig": "TrainConfig",
    "Trainer": "Trainer",
    "train_policy": "train",
    "train_parser": "build_parser",
    "train_config_from_args": "config_from_args",
}
"""Exported name -> name in `spd_policy._train`, loaded on first use."""


def __getattr__(name: str):
    # The trainer loads lazily, so that `python -m spd_policy._train` (torchrun) runs the module fresh
    # instead of over a copy imported by this package.
    if name in _LAZY_TRAINING:
        from spd_policy import _train as _train

        return getattr(_train, _LAZY_TRAINING[name])
    raise AttributeError(f"module 'spd_policy' has no attribute {name!r}")


def run_bench(argv: list[str] | None = None) -> dict:
    """`spd bench policy`: training step, MFU and inference latency; argv as the command's options, returns one JSON-able dict (keys name figure and unit)."""
    from spd_policy._bench import run

    return run(list(argv or []))


__all__ = [
    "CAMERA_NAMES",
    "CONTROL_RATE_HZ",
    "IMAGE_EVERY_STEPS",
    "IMAGE_HW",
    "JOINT_DIM",
    "NORM_STATS_JSON",
    "AugmentConfig",
    "CheckpointError",
    "Ema",
    "InferenceEngine",
    "InvalidConfigError",
    "InvalidInputError",
    "MissingExtraError",
    "Normalization",
    "OptimConfig",
    "Policy",
    "PolicyBatch",
    "PolicyBatchError",
    "PolicyConfig",
    "PolicyRuntime",
    "PolicyServer",
    "PolicyServerError",
    "RemotePolicy",
    "SpdPolicyError",
    "SyntheticTask",
    "TrainConfig",
    "Trainer",
    "UnknownChoiceError",
    "VisionConfig",
    "WeightLoadingError",
    "__version__",
    "build_encoder",
    "build_optimizers",
    "count_parameters",
    "ema_decay",
    "load_dinov3_weights",
    "load_model_weights",
    "load_normalization",
    "load_policy",
    "resolve_checkpoint",
    "run_bench",
    "save_checkpoint",
    "serve",
    "split_parameters",
    "train_config_from_args",
    "train_parser",
    "train_policy",
]
