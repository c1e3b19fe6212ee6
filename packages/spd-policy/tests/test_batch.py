import pytest
import torch

from spd_policy._batch import CAMERA_NAMES, IMAGE_HW, JOINT_DIM, PolicyBatch
from spd_policy._errors import PolicyBatchError
from spd_policy._model import PolicyConfig
from spd_policy._synthetic import SyntheticTask


def _published_shape_batch(B: int = 1, T: int = 16) -> PolicyBatch:
    S = T // 8
    return PolicyBatch(
        proprio=torch.zeros(B, T, JOINT_DIM),
        prev_action=torch.zeros(B, T, JOINT_DIM),
        actions=torch.zeros(B, T, JOINT_DIM),
        timestamps_s=torch.arange(T).float().expand(B, T) / 30,
        valid=torch.ones(B, T, dtype=torch.bool),
        image_step_index=torch.arange(S) * 8,
        images=torch.zeros(B, S, len(CAMERA_NAMES), 3, *IMAGE_HW, dtype=torch.uint8),
    )


def test_a_batch_with_the_documented_shapes_validates():
    _published_shape_batch().validate()


def test_synthetic_batches_validate_against_their_config():
    cfg = PolicyConfig.tiny()
    SyntheticTask(cfg, 3).batch(7).validate(image_hw=cfg.image_hw, n_steps=cfg.seq_steps)


def test_wrong_dtype_error_names_field_shape_and_dtype():
    b = _published_shape_batch()
    b.proprio = b.proprio.double()
    with pytest.raises(PolicyBatchError, match=r"'proprio'.*\(1, 16, 56\).*float32.*float64"):
        b.validate()


def test_wrong_image_shape_error_names_images():
    b = _published_shape_batch()
    b.images = b.images[..., :160, :]
    with pytest.raises(PolicyBatchError, match="'images'"):
        b.validate()


def test_image_step_index_must_be_every_eighth_step():
    b = _published_shape_batch()
    b.image_step_index = torch.tensor([1, 9])
    with pytest.raises(PolicyBatchError, match="image_step_index"):
        b.validate()


def test_a_batch_needs_images_or_features():
    b = _published_shape_batch()
    b.images = None
    with pytest.raises(PolicyBatchError, match="image_features"):
        b.validate()


def test_from_mapping_lists_missing_fields_and_round_trips():
    b = _published_shape_batch()
    m = b.to_mapping()
    again = PolicyBatch.from_mapping({**m, "extra": 1})
    assert all(torch.equal(getattr(again, k), v) for k, v in m.items())
    del m["valid"]
    with pytest.raises(PolicyBatchError, match="valid"):
        PolicyBatch.from_mapping(m)


def test_from_mapping_accepts_numpy_arrays():
    m = {k: v.numpy() for k, v in _published_shape_batch().to_mapping().items()}
    PolicyBatch.from_mapping(m).validate()


def test_spec_describes_the_fields_that_validate_accepts():
    spec = PolicyBatch.spec(batch_size=1, n_steps=16)
    b = _published_shape_batch()
    assert set(spec) == set(PolicyBatch.FIELDS)
    for name, tensor in b.to_mapping().items():
        shape = spec[name]["shape"]
        assert tuple(tensor.shape) in (shape, shape[1:]), name  # image_step_index may drop B
        assert str(tensor.dtype).removeprefix("torch.") in spec[name]["dtypes"], name
