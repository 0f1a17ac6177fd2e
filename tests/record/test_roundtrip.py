"""Every event type through both sinks and back; the files are what Rerun and Foxglove expect."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

from radt import record

RNG = np.random.default_rng(0)


def _events():
    f32 = lambda *s: RNG.standard_normal(s).astype(np.float32)  # noqa: E731
    T = 12
    lo = f32(2, 10)
    boxes = np.concatenate([lo, lo + 0.2], axis=1)
    return [
        record.RunInfo.current("roundtrip", {"env": {"name": "fetch"}, "seed": 3}),
        record.Scalars(step=10, values={"loss/action": 0.25, "loss/avoid": 0.125, "lr": 3e-4}),
        record.Scalars(step=3, values={"mnc": 1.5, "success_rate": 0.75}, timeline="eval_round"),
        record.Scene(
            env="fetch",
            box_mins=[[1.0, 0.4, 0.0]],
            box_sizes=[[0.7, 0.8, 0.4]],
            box_labels=["table"],
            meshes=[record.Mesh("robot0:link", f32(5, 3), [[0, 1, 2], [2, 3, 4]])],
            body_poses=[[1, 0, 0, 0, 0.5, 0.5, 0.5]],
        ),
        record.Scene(
            env="maze",
            box_mins=f32(3, 2),
            box_sizes=np.ones((3, 2)),
            box_colors=np.tile(np.uint8([1, 2, 3, 255]), (3, 1)),
        ),
        record.Prompt(episode=0, env="fetch", goal=f32(10), avoid_boxes=boxes, z=1, box_dims=(0, 1, 2)),
        record.Rollout(
            episode=0,
            env="fetch",
            states=f32(T + 1, 10),
            actions=f32(T, 4),
            costs=(f32(T) > 0).astype(np.float32),
            inside=f32(T, 2) > 0,
            success=True,
            body_poses=f32(T + 1, 1, 7),
        ),
        record.Rollout(
            episode=1,
            env="cardio",
            states=(f32(T + 1, 15) > 0).astype(np.float32),
            actions=np.arange(T) % 15,
            costs=np.zeros(T),
            inside=np.zeros((T, 1), bool),
            success=False,
        ),
        record.Prompt(episode=2, env="maze", goal=f32(4), avoid_boxes=np.zeros((0, 8)), z=0),
        record.RolloutStep(episode=2, env="maze", step=0, state=f32(4), action=f32(2), cost=1.0, inside=[True]),
        record.RolloutStep(episode=2, env="maze", step=1, state=f32(4), action=f32(2), cost=0.0, inside=[False]),
        record.RelabelSample(
            sample=0,
            env="fetch",
            points=f32(30, 3),
            concave=[0, 4, 9, 2],
            convex=[0, 9, 2],
            nooks=[4],
            border_points=f32(1, 2, 3),
            centroids=f32(2, 3),
            boxes=boxes,
            z=1,
        ),
        record.RelabelSample(sample=1, env="maze", points=f32(20, 2), z=0),
        record.Attention(
            episode=0,
            step=5,
            array=RNG.random((4, 4, 1, 110), dtype=np.float32),
            tokens=["z", "i_b", "box[0]", "i_g", "goal", "e"] + [f"t{i}" for i in range(104)],
        ),
        record.Attention(episode=0, step=6, array=RNG.random((2, 1, 3, 4), dtype=np.float32)),
    ]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    events = _events()
    rec = record.open_recorder(tmp_path_factory.mktemp("rt") / "run", run_name="roundtrip")
    for e in events:
        rec.emit(e)
    rec.close()
    return events, {p.suffix: p for p in rec.paths}


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_what_was_written_is_what_is_read(written, suffix):
    events, paths = written
    back = list(record.read(paths[suffix]))
    assert [type(e) for e in back] == [type(e) for e in events]
    for a, b in zip(events, back):
        assert record.events_equal(a, b), (type(a).__name__, a, b)
    att = [b for b in back if isinstance(b, record.Attention)][0]
    assert att.array.dtype == np.float32 and att.array.tobytes() == events[-2].array.tobytes()


def _rerun_cli() -> Path:
    import rerun_cli

    # the Rust binary itself: the Python `rerun` wrapper can leave the real process behind
    return Path(rerun_cli.__file__).parent / "rerun"


def test_rerun_verifies_the_rrd_and_it_has_a_blueprint(written):
    _, paths = written
    out = subprocess.run(
        [str(_rerun_cli()), "rrd", "verify", str(paths[".rrd"])], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    from rerun.chunk import RrdReader

    r = RrdReader(str(paths[".rrd"]))
    assert [s.application_id for s in r.recordings()] == ["radt_lab"]
    assert r.blueprints(), "no default blueprint was sent"
    entities = {c.entity_path for c in r.stream().to_chunks()}
    for expected in (
        "/world/episodes/0/avoid",
        "/world/episodes/0/path",
        "/world/fetch/robot0\\:link",
        "/genes/episodes/1/states",
        "/maze/episodes/2/path",
        "/relabel/concave_hull",
        "/attention/0",
        "/curves/loss/action",
        "/notes",
        "/_events",
    ):
        assert expected in entities, (expected, sorted(entities))
    # curves are drawn (buffered and sent as columns) at their steps, on their own timeline
    chunks = [c.to_record_batch() for c in r.stream().to_chunks() if c.entity_path == "/curves/mnc"]
    batches = [b for b in chunks if "Scalars:scalars" in b.schema.names]
    assert [(b.column("eval_round").to_pylist(), b.column("Scalars:scalars").to_pylist()) for b in batches] == [
        ([3], [[1.5]])
    ]
    # attention on the prompt, one named curve per prompt token: last layer, mean over heads
    ev = next(e for e in _events() if isinstance(e, record.Attention) and e.tokens)
    att = [c.to_record_batch() for c in r.stream().to_chunks() if c.entity_path == f"/attention_prompt/{ev.episode}"]
    labels = [b.column("SeriesLines:names").to_pylist() for b in att if "SeriesLines:names" in b.schema.names]
    assert labels == [[[f"attention on {t}, episode {ev.episode}" for t in ("z", "i_b", "box[0]", "i_g", "goal", "e")]]]
    vals = [b.column("Scalars:scalars").to_pylist() for b in att if "Scalars:scalars" in b.schema.names]
    assert len(vals) == 1 and len(vals[0][0]) == 6
    # the curve's legend says its name (a static SeriesLines), not the entity's last path part
    names = [b.column("SeriesLines:names").to_pylist() for b in chunks if "SeriesLines:names" in b.schema.names]
    assert names == [[["mnc"]]]


def test_rerun_cli_rejects_a_broken_rrd(tmp_path):
    # the verification above can fail: a file cut in half does not verify
    src = tmp_path / "a.rrd"
    rec = record.open_recorder(src, sinks="rrd")
    rec.emit(record.Attention(episode=0, step=0, array=np.ones((4, 4, 1, 500), np.float32)))
    rec.close()
    data = src.read_bytes()
    (tmp_path / "b.rrd").write_bytes(data[: len(data) // 2])
    out = subprocess.run([str(_rerun_cli()), "rrd", "verify", str(tmp_path / "b.rrd")], capture_output=True, timeout=60)
    assert out.returncode != 0


def test_mcap_summary_lists_channels_schemas_and_metadata(written):
    from mcap.reader import make_reader

    _, paths = written
    with open(paths[".mcap"], "rb") as f:
        r = make_reader(f)
        s = r.get_summary()
        got = {c.topic: s.schemas[c.schema_id].name for c in s.channels.values()}
        meta = {m.name: m.metadata for m in r.iter_metadata()}
    assert got["/scene"] == "foxglove.SceneUpdate"
    assert got["/tf"] == "foxglove.FrameTransforms"
    assert got["/genes"] == "foxglove.RawImage"
    assert got["/radt/attention_image"] == "foxglove.RawImage"
    for kind, name in [
        ("scalars", "radt.Scalars"),
        ("rollout_step", "radt.RolloutStep"),
        ("prompt", "radt.Prompt"),
        ("relabel_sample", "radt.RelabelSample"),
        ("rollout", "radt.Rollout"),
        ("attention", "radt.Attention"),
        ("scene", "radt.Scene"),
    ]:
        assert got[f"/radt/{kind}"] == name
    assert meta["radt.RunInfo"]["run_name"] == "roundtrip"
    assert s.statistics.channel_message_counts  # a summary with statistics: Foxglove can seek


def test_mcap_scene_update_draws_boxes_goal_and_path(written):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    events, paths = written
    with open(paths[".mcap"], "rb") as f:
        ents = {}
        for _, _, _, msg in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
            topics=["/scene"]
        ):
            ents.update({e.id: e for e in msg.entities})
    prompt, rollout = events[5], events[6]
    cube = ents["episode/0/avoid"].cubes[0]
    lo, hi = prompt.avoid_boxes[0, :3], prompt.avoid_boxes[0, 10:13]
    np.testing.assert_allclose([cube.size.x, cube.size.y, cube.size.z], hi - lo, rtol=1e-6)
    np.testing.assert_allclose([cube.pose.position.x, cube.pose.position.y], ((lo + hi) / 2)[:2], rtol=1e-6)
    assert len(ents["episode/0/goal"].spheres) == 1
    pts = ents["episode/0/path"].lines[0].points
    np.testing.assert_allclose([[p.x, p.y, p.z] for p in pts], rollout.states[:, :3], rtol=1e-6)
    assert len(ents["relabel/0"].cubes) == 2


def test_mcap_attention_image_is_the_exact_grid(written):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    events, paths = written
    with open(paths[".mcap"], "rb") as f:
        imgs = [
            m
            for _, _, _, m in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/radt/attention_image"]
            )
        ]
    a = events[-2].array
    assert (imgs[0].height, imgs[0].width, imgs[0].encoding) == (16, 110, "32FC1")
    assert np.array_equal(np.frombuffer(imgs[0].data, "<f4").reshape(a.shape), a)


# ------------------------------------------------------------------------------------ bad files
def test_missing_file(tmp_path):
    with pytest.raises(record.RecordingError, match="no such recording"):
        record.read(tmp_path / "nope.rrd")


@pytest.mark.parametrize(
    "content", [b"", b"hello world, not a recording", b"RRF2" + bytes(range(256)) * 4, b"\x89MCAP0\r\n" + b"\x00" * 50]
)
def test_corrupt_files_raise_recording_error(tmp_path, content):
    p = tmp_path / "bad.rrd"
    p.write_bytes(content)
    with pytest.raises(record.RecordingError):
        record.read(p)


def test_foreign_rrd_and_mcap(tmp_path):
    import foxglove
    import rerun as rr

    rec = rr.RecordingStream("someone_else")
    rec.save(str(tmp_path / "f.rrd"))
    rec.log("/points", rr.Points3D([[0, 0, 0]]))
    rec.disconnect()
    ctx = foxglove.Context()
    with foxglove.open_mcap(tmp_path / "f.mcap", context=ctx):
        foxglove.Channel("/radt/fake", context=ctx).log({"no": "seq"})
    for p in (tmp_path / "f.rrd", tmp_path / "f.mcap"):
        with pytest.raises(record.RecordingError, match="holds no radt events"):
            record.read(p)


def test_truncated_files_give_a_prefix_or_a_clear_error(written, tmp_path):
    events, paths = written
    for suffix, p in paths.items():
        data = p.read_bytes()
        for frac in (0.1, 0.5, 0.9):
            cut = tmp_path / f"cut{frac}{suffix}"
            cut.write_bytes(data[: int(len(data) * frac)])
            try:
                back = list(record.read(cut))
            except record.RecordingError:
                continue
            assert len(back) <= len(events)  # a cut in the footer or summary loses no event
            assert all(record.events_equal(a, b) for a, b in zip(events, back)), (suffix, frac)


def test_an_rrd_cut_inside_its_last_frame_reads_every_event_before_it(written, tmp_path):
    """A writer killed while writing a frame (the footer, the largest and last, most often) leaves a
    frame header whose payload is not all there; Rerun's reader refuses that whole file, ours reads
    the frames before it, and `repair` rewrites them (what the eval-kill probe once hit)."""
    from radt.record.reader import RRD_FRAME_HEADER, RRD_STREAM_HEADER, rrd_whole_frames
    from radt.record.repair import repair

    events, paths = written
    data = paths[".rrd"].read_bytes()
    starts, at = [], RRD_STREAM_HEADER
    while at + RRD_FRAME_HEADER.size <= len(data):
        kind, length = RRD_FRAME_HEADER.unpack_from(data, at)
        if at + RRD_FRAME_HEADER.size + length > len(data):
            break  # the stream footer's bytes, read as a frame header
        starts.append((at, kind, length))
        at += RRD_FRAME_HEADER.size + length
    last, kind, length = starts[-1]
    assert kind == 0, "the file's last frame is its End frame (the footer)"
    cut = tmp_path / "cut.rrd"
    cut.write_bytes(data[: last + RRD_FRAME_HEADER.size + length // 2])
    assert rrd_whole_frames(cut) == last
    back = list(record.read(cut))
    assert len(back) == len(events) and all(record.events_equal(a, b) for a, b in zip(events, back))
    fixed = repair(cut)
    assert len(list(record.read(fixed))) == len(events)
