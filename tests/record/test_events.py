"""The event vocabulary: checks on construction, the exact codec, the recorder's fan-out."""

import json

import numpy as np
import pytest

from radt import record
from radt.record import events as E


def test_bad_shapes_name_the_value_and_what_was_expected():
    with pytest.raises(ValueError, match=r"Prompt.avoid_boxes.*\(n, 6\)"):
        record.Prompt(episode=0, env="fetch", goal=np.zeros(3), avoid_boxes=np.zeros((1, 4)))
    with pytest.raises(ValueError, match=r"Rollout.costs: length 4, expected 5"):
        record.Rollout(
            episode=0,
            env="maze",
            states=np.zeros((6, 4)),
            actions=np.zeros((5, 2)),
            costs=np.zeros(4),
            inside=np.zeros((5, 1), bool),
        )
    with pytest.raises(ValueError, match=r"Attention.tokens: length 2, expected 3"):
        record.Attention(episode=0, step=0, array=np.zeros((1, 1, 1, 3)), tokens=["z", "goal"])
    with pytest.raises(ValueError, match=r"RelabelSample.nooks: indices must lie in \[0, 4\)"):
        record.RelabelSample(sample=0, env="fetch", points=np.zeros((4, 3)), nooks=[7])
    with pytest.raises(ValueError, match="body_poses"):
        record.Rollout(
            episode=0,
            env="fetch",
            states=np.zeros((3, 10)),
            actions=np.zeros((2, 4)),
            costs=np.zeros(2),
            inside=np.zeros((2, 1), bool),
            body_poses=np.zeros((2, 5, 7)),
        )


def test_codec_is_exact_and_json():
    rng = np.random.default_rng(1)
    small = rng.standard_normal(5).astype(np.float32)
    big = rng.standard_normal((4, 4, 1, 110)).astype(np.float32)
    ev = record.Attention(episode=2, step=7, array=big, tokens=[f"s_{i}" for i in range(110)])
    d = json.loads(json.dumps(E.encode(ev)))
    assert "base64" in d["array"]  # large arrays travel as their exact bytes
    back = E.decode(d)
    assert back.array.dtype == np.float32 and np.array_equal(back.array, big)

    p = record.Prompt(episode=0, env="maze", goal=small[:4], avoid_boxes=np.zeros((0, 8)), z=0)
    d = json.loads(json.dumps(E.encode(p)))
    assert isinstance(d["goal"], list)  # small arrays stay readable in Foxglove's message panels
    back = E.decode(d)
    assert back.avoid_boxes.shape == (0, 8) and np.array_equal(back.goal, small[:4])

    s = record.Scalars(step=3, values={"loss": float("nan"), "lr": float("inf"), "x": 0.1})
    back = E.decode(json.loads(json.dumps(E.encode(s), allow_nan=False)))  # strict JSON: Foxglove parses it
    assert record.events_equal(s, back) and np.isnan(back.values["loss"])


def test_events_equal_sees_a_one_ulp_change():
    a = record.Attention(episode=0, step=0, array=np.full((1, 1, 1, 2), 0.5, np.float32))
    b = record.Attention(episode=0, step=0, array=np.nextafter(a.array, np.float32(1)))
    assert record.events_equal(a, a) and not record.events_equal(a, b)


def test_decode_rejects_unknown_kind_and_encode_rejects_non_events():
    with pytest.raises(record.RecordingError, match="unknown event kind"):
        E.decode({"kind": "teleport"})
    with pytest.raises(TypeError, match="not a recording event"):
        E.encode({"kind": "scalars"})


def test_empty_recorder_is_a_noop(tmp_path):
    rec = record.open_recorder(tmp_path / "x", sinks=[])
    assert not rec.enabled and rec.paths == []
    rec.emit(record.Scalars(step=0, values={"a": 1.0}))
    rec.close()
    assert list(tmp_path.iterdir()) == []


def test_open_recorder_paths_and_bad_sink(tmp_path):
    with pytest.raises(ValueError, match=r"unknown sink\(s\) \['csv'\]"):
        record.open_recorder(tmp_path / "x", sinks=["rrd", "csv"])
    rec = record.open_recorder(tmp_path / "hulls.rrd", sinks="rrd")  # the CLI's --out form
    rec.close()
    assert rec.paths == [tmp_path / "hulls.rrd"]
    rec = record.open_recorder(tmp_path, sinks=["mcap"])  # a run directory
    rec.close()
    assert rec.paths == [tmp_path / "recording.mcap"]
