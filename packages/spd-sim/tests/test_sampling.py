"""The recorded sampler: every value drawn by key, replayed exactly; mismatching replays fail naming the key
or the valid options; task samples round-trip through JSON bit for bit."""

import json

import numpy as np
import pytest

from spd_sim._errors import InvalidTaskSample
from spd_sim._sampling import SAMPLE_SCHEMA_VERSION, Sampler, TaskSample


def draw_all(sampler: Sampler) -> list:
    return [
        sampler.uniform("a/x_m", 0.0, 1.0),
        sampler.uniform_vec("a/xy_m", [0.0, -1.0], [1.0, 1.0]).tolist(),
        sampler.integer("a/count", 2, 9),
        sampler.choice("a/shape", ["round", "square", "slim"]),
        sampler.permutation("a/order", 5),
    ]


def test_replay_returns_the_drawn_values_bit_for_bit():
    drawing = Sampler(seed=42)
    drawn = draw_all(drawing)
    replaying = Sampler(values=json.loads(json.dumps(drawing.values)))
    assert draw_all(replaying) == drawn
    assert replaying.unused_keys() == []


def test_same_seed_draws_the_same_values_and_other_seeds_do_not():
    assert draw_all(Sampler(seed=1)) == draw_all(Sampler(seed=1))
    assert draw_all(Sampler(seed=1)) != draw_all(Sampler(seed=2))


def test_values_are_plain_json_types():
    sampler = Sampler(seed=0)
    draw_all(sampler)
    for value in sampler.values.values():
        assert isinstance(value, int | float | str | list)
        if isinstance(value, list):
            assert all(isinstance(v, int | float) and not isinstance(v, np.generic) for v in value)


def test_drawing_a_key_twice_is_an_error():
    sampler = Sampler(seed=0)
    sampler.uniform("k", 0, 1)
    with pytest.raises(KeyError, match="'k' drawn twice"):
        sampler.uniform("k", 0, 1)


def test_replay_without_a_key_names_the_key():
    with pytest.raises(InvalidTaskSample, match="no value 'a/x_m'"):
        Sampler(values={}).uniform("a/x_m", 0, 1)


def test_replayed_choice_outside_the_options_lists_them():
    with pytest.raises(InvalidTaskSample, match=r"\['round', 'square'\]"):
        Sampler(values={"s": "barrel"}).choice("s", ["round", "square"])


def test_replayed_permutation_must_be_one():
    with pytest.raises(InvalidTaskSample, match="not a permutation of 3"):
        Sampler(values={"p": [0, 0, 2]}).permutation("p", 3)


def test_unused_keys_lists_values_the_build_never_asked_for():
    sampler = Sampler(values={"a": 1.0, "b": 2.0})
    sampler.uniform("a", 0, 1)
    assert sampler.unused_keys() == ["b"]


def test_sampler_needs_exactly_one_of_seed_and_values():
    with pytest.raises(ValueError, match="exactly one"):
        Sampler()
    with pytest.raises(ValueError, match="exactly one"):
        Sampler(seed=1, values={})


def test_task_sample_json_round_trip_keeps_floats_exact():
    values = {"x": 0.1 + 0.2, "third": 1 / 3, "tiny": 5e-324, "vec": [np.nextafter(1.0, 2.0)], "n": 3}
    sample = TaskSample(task="t", scene="s", seed=7, values=values, software={"spd_sim": "0.1.0"})
    back = TaskSample.from_json(sample.to_json())
    assert back == sample
    assert back.values["x"].hex() == (0.1 + 0.2).hex()


@pytest.mark.parametrize(
    ("raw", "message"),
    [
        ("[1, 2]", "must be a JSON object"),
        ("{not json", "not valid JSON"),
        ('{"task": "t", "scene": "s"}', "lacks fields"),
        ('{"task": "t", "scene": "s", "seed": 0, "values": {}, "extra": 1}', "unknown fields"),
        (
            '{"task": "t", "scene": "s", "seed": 0, "values": {}, "version": 99}',
            "version 99 is not supported",
        ),
    ],
)
def test_malformed_task_samples_say_what_is_wrong(raw, message):
    with pytest.raises(InvalidTaskSample, match=message):
        TaskSample.from_json(raw)


def test_samples_carry_the_schema_version():
    sample = TaskSample(task="t", scene="s", seed=0, values={})
    assert json.loads(sample.to_json())["version"] == SAMPLE_SCHEMA_VERSION
