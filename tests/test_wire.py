"""The boundary's message codec (``ifo_bench.harness.wire``): every kind round-trips, and
what is not a message of the codec is refused with :class:`WireError`, never run."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from ifo_bench.harness import wire


def test_general_messages_round_trip_plain_data_and_arrays():
    message = ["ok", {"obs": np.arange(6, dtype=np.float32).reshape(2, 3), "n": 3, "x": float("inf"), "t": (1, "a"),
                      "b": b"\x00\x01", "none": None, "flag": True}]
    kind, back = wire.decode_any(wire.encode(message))
    assert kind == wire.GENERAL
    assert back[1]["obs"].dtype == np.float32 and np.array_equal(back[1]["obs"], message[1]["obs"])
    assert back[1]["x"] == float("inf") and back[1]["t"] == (1, "a") and back[1]["b"] == b"\x00\x01"
    assert back[1]["none"] is None and back[1]["flag"] is True


@pytest.mark.parametrize("value", [object(), np.array([object()]), {1: "int key"}, {"$a": 0}, lambda: 0])
def test_what_is_not_plain_data_cannot_be_sent(value):
    with pytest.raises(wire.WireError):
        wire.encode(["x", value])


def test_one_env_step_and_its_result_round_trip():
    kind, (index, action) = wire.decode_any(wire.encode_step(3, np.array([0.5, -1.0], np.float32)))
    assert kind == wire.STEP and index == 3 and action.tolist() == [0.5, -1.0] and action.dtype == np.float32
    kind, (obs, reward, terminated, truncated, steps) = wire.decode_any(
        wire.encode_stepped(np.ones((2, 2), np.uint8), 1.25, True, False, 7))
    assert kind == wire.STEPPED and obs.shape == (2, 2) and obs.dtype == np.uint8
    assert (reward, terminated, truncated, steps) == (1.25, True, False, 7)


def test_a_vector_step_round_trips_in_order():
    actions = [np.full(3, i, np.float32) for i in range(4)]
    kind, steps = wire.decode_any(wire.encode_steps([0, 2, 5, 1], actions))
    assert kind == wire.STEPS and [i for i, _ in steps] == [0, 2, 5, 1]
    assert [a.tolist() for _, a in steps] == [a.tolist() for a in actions]
    results = [(np.full((4, 4, 3), i, np.uint8), 0.5 * i, i == 1, i == 2, 100 + i) for i in range(4)]
    kind, back = wire.decode_any(wire.encode_steppeds(results))
    assert kind == wire.STEPPEDS and len(back) == 4
    for (obs, reward, terminated, truncated, used), expected in zip(back, results, strict=True):
        assert np.array_equal(obs, expected[0]) and obs.dtype == np.uint8
        assert (reward, terminated, truncated, used) == expected[1:]
        assert type(reward) is float and type(terminated) is bool and type(used) is int
    back[0][0][0, 0, 0] = 9
    assert back[1][0][0, 0, 0] == 1, "each env's observation is its own"


def test_an_evaluation_array_round_trips():
    kind, array = wire.decode_any(wire.encode_array(np.array([[1, 2]], np.int64)))
    assert kind == wire.ARRAY and array.tolist() == [[1, 2]] and array.dtype == np.int64


@pytest.mark.parametrize("data", [
    b"", b"?", b"Jxx", wire.GENERAL + b"\xff\xff\xff\xff{}",  # unknown kind, truncated header, lengths past the end
    wire.encode_step(0, np.zeros(3))[:-1],  # an array shorter than its shape says
    wire.encode_steppeds([(np.zeros(3), 0.0, False, False, 1)] * 2)[:-4],
    wire.STEPS + b"\x05\x00\x00\x00",  # five envs and no fields
    wire.encode_steps([0, 1], [np.zeros(2), np.zeros(2)]).replace(b"\x02\x00\x00\x00", b"\x03\x00\x00\x00", 1),
    wire.ARRAY + wire.encode_array(np.zeros(2))[1:].replace(b"<f8", b"|O\x00"),  # an object array
    pickle.dumps(["ok", 1]),  # a pickle is not a message (unpickling would run code)
])
def test_what_is_not_a_message_of_the_codec_is_refused(data):
    with pytest.raises(wire.WireError):
        wire.decode_any(data)
