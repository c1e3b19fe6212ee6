"""Both ends of every data path agree: wire messages <-> recorder streams <-> spd-data's episode schema,
and the WebXR page <-> the WebXR server."""

import numpy as np
import pytest

from spd_hw import _messages as messages
from spd_hw import _recorder as recorder
from spd_hw import _webxr as webxr


def test_recorded_arm_and_hand_datasets_are_the_state_message_fields():
    assert set(recorder.EPISODE_STREAMS["left_arm"].datasets) == set(messages.ArmState.SCHEMA)
    assert set(recorder.EPISODE_STREAMS["left_hand"].datasets) == set(messages.HandState.SCHEMA)
    for name, (dtype, shape) in messages.ArmState.SCHEMA.items():
        rec_dtype, rec_shape = recorder.EPISODE_STREAMS["left_arm"].datasets[name]
        assert rec_shape == shape and np.dtype(rec_dtype).kind == np.dtype(dtype).kind, name


def test_recorder_streams_match_spd_data_real_episode_schema():
    schema = pytest.importorskip("spd_data._schema")
    assert schema.REAL_SCHEMA == recorder.SCHEMA and schema.REAL_SCHEMA_VERSION == recorder.SCHEMA_VERSION
    assert set(schema.REAL_STREAMS) == set(recorder.EPISODE_STREAMS)
    for name, spec in schema.REAL_STREAMS.items():
        ours = recorder.EPISODE_STREAMS[name]
        assert spec.nominal_rate_hz == ours.rate_hz, name
        for ds_name, ds in spec.datasets.items():
            if not ds.required and ds_name not in ours.datasets:
                continue
            assert ds_name in ours.datasets, (name, ds_name)
            dtype, shape = ours.datasets[ds_name]
            if ds.vlen:
                assert dtype is recorder.VLEN_U8
            else:
                assert shape == ds.tail and np.dtype(dtype) == np.dtype(ds.dtype), (name, ds_name)


def test_camera_streams_are_named_for_spd_sim_cameras():
    import spd_sim

    assert {messages.CameraFrame.topic(c) for c in spd_sim.CAMERA_NAMES} == {
        s for s in recorder.EPISODE_STREAMS if s.startswith("cam_")
    }


def test_the_webxr_page_sends_what_the_server_parses():
    page = webxr.PAGE
    assert "type: 'poses'" in page and "p: [a.x, a.y, a.z]" in page and "q: [o.x, o.y, o.z, o.w]" in page
    server = webxr.WebXrServer()
    assert server.handle('{"type": "poses", "left": {"p": [0, 1, 0], "q": [0, 0, 0, 1]}, "right": null}')
