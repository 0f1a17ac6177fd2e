import numpy as np
import pytest

import radt.data.collect as C
from radt.data.dataset import Dataset, DatasetError

ARRAYS = ("states", "actions", "lengths", "terminations", "truncations")


def _same(a: Dataset, b: Dataset):
    for n in ARRAYS:
        np.testing.assert_array_equal(getattr(a, n), getattr(b, n))


def test_same_seed_same_bytes_whatever_the_workers(tmp_path):
    one = C.collect("maze", steps=900, out=tmp_path / "w1", workers=1, progress=False, shard_episodes=1)
    two = C.collect("maze", steps=900, out=tmp_path / "w2", workers=2, progress=False, shard_episodes=1)
    _same(one, two)
    assert len(one) == 3 and one.n_steps == 900 and one.states.shape == (3, 301, 4)
    assert one.truncations[:, -1].all() and not one.terminations.any()  # collection never ends on success
    other = C.collect("maze", steps=900, out=tmp_path / "s1", seed=1, workers=1, progress=False, shard_episodes=1)
    assert not np.array_equal(one.states, other.states)
    assert one.meta["dataset_id"] == "radt/maze/random-900-v0" and one.meta["seed"] == 0
    assert not (tmp_path / "w1.partial").exists()  # shards are cleaned up once the folder is whole


def _killed_at_shard(n: int, real=C._run_shard):
    """A _run_shard that is interrupted (as by Ctrl-C) when the n-th shard starts."""
    calls = []

    def run(args):
        calls.append(args)
        if len(calls) == n:
            raise KeyboardInterrupt("killed")
        return real(args)

    return run


def test_interrupted_collect_resumes_to_the_same_dataset(tmp_path, monkeypatch):
    real = C._run_shard
    monkeypatch.setattr(C, "_run_shard", _killed_at_shard(2))
    with pytest.raises(KeyboardInterrupt):
        C.collect("maze", steps=900, out=tmp_path / "d", workers=1, progress=False, shard_episodes=1)
    assert not (tmp_path / "d").exists()  # nothing that loads as complete
    assert len(list((tmp_path / "d.partial").glob("shard-*.npz"))) == 1
    monkeypatch.setattr(C, "_run_shard", real)
    resumed = C.collect("maze", steps=900, out=tmp_path / "d", workers=1, progress=False, shard_episodes=1)
    fresh = C.collect("maze", steps=900, out=tmp_path / "f", workers=1, progress=False, shard_episodes=1)
    _same(resumed, fresh)


def test_a_shorter_collection_reuses_the_shards_of_a_longer_one(tmp_path, monkeypatch):
    real = C._run_shard
    monkeypatch.setattr(C, "_run_shard", _killed_at_shard(3))
    with pytest.raises(KeyboardInterrupt):
        C.collect("maze", steps=1500, out=tmp_path / "d", workers=1, progress=False, shard_episodes=1)

    def must_not_run(args):
        raise AssertionError(f"shard {args} should have been reused")

    monkeypatch.setattr(C, "_run_shard", must_not_run)
    short = C.collect("maze", steps=600, out=tmp_path / "d", workers=1, progress=False, shard_episodes=1)
    monkeypatch.setattr(C, "_run_shard", real)
    fresh = C.collect("maze", steps=600, out=tmp_path / "f", workers=1, progress=False, shard_episodes=1)
    _same(short, fresh)


def test_resume_refuses_another_collections_shards(tmp_path):
    part = tmp_path / "d.partial"
    part.mkdir()
    (part / "plan.json").write_text('{"env": "maze", "seed": 9, "shard_episodes": 1}')
    with pytest.raises(DatasetError, match="another collection"):
        C.collect("maze", steps=900, out=tmp_path / "d", workers=1, progress=False, shard_episodes=1)


def test_cardio_is_one_walk_cut_into_30_step_trajectories(tmp_path):
    ds = C.collect("cardio", steps=95, out=tmp_path / "c", progress=False)
    assert ds.states.shape == (3, 31, 15) and ds.actions.shape == (3, 30) and ds.actions.dtype == np.int64
    # consecutive trajectories share their boundary state: it is one walk
    np.testing.assert_array_equal(ds.states[0, -1], ds.states[1, 0])
    np.testing.assert_array_equal(ds.states[1, -1], ds.states[2, 0])
    assert set(np.unique(ds.states)) <= {0.0, 1.0}


@pytest.mark.parametrize(
    "kwargs, msg",
    [
        ({"env": "atari"}, "unknown environment"),
        ({"env": "maze", "steps": 0}, "positive"),
        ({"env": "maze", "steps": 10, "workers": 0}, "workers"),
        ({"env": "cardio", "steps": 10}, "at least 30"),
    ],
)
def test_bad_arguments(tmp_path, kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        C.collect(out=tmp_path / "x", progress=False, **kwargs)


def test_overwrite_replaces_only_a_dataset(tmp_path):
    from radt.data.collect import collect
    from radt.data.dataset import DatasetError

    keep = tmp_path / "notes"
    keep.mkdir()
    (keep / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="not a radt dataset"):
        collect("cardio", steps=60, out=keep, workers=1, progress=False, overwrite=True)
    assert (keep / "keep.txt").read_text() == "mine"
    # a file named meta.json is not enough (#28.3): its format must be a dataset's; a link is never followed
    for text in ('{"name": "my project"}', "[1, 2]", "not json", '{"format": "radt-checkpoint"}'):
        (keep / "meta.json").write_text(text)
        with pytest.raises(DatasetError, match="not a radt dataset"):
            collect("cardio", steps=60, out=keep, workers=1, progress=False, overwrite=True)
        assert (keep / "keep.txt").read_text() == "mine"
    (tmp_path / "link").symlink_to(keep)
    with pytest.raises(DatasetError, match="symlink"):
        collect("cardio", steps=60, out=tmp_path / "link", workers=1, progress=False, overwrite=True)
    assert (keep / "keep.txt").read_text() == "mine"
    ds = tmp_path / "ds"
    collect("cardio", steps=60, out=ds, workers=1, progress=False)
    collect("cardio", steps=90, out=ds, workers=1, progress=False, overwrite=True)  # a dataset: replaced


def test_episode_steps_collects_longer_walks_and_says_so(tmp_path):
    ds = C.collect("maze", steps=1200, out=tmp_path / "long", workers=1, progress=False, episode_steps=600)
    assert ds.lengths.tolist() == [600, 600] and ds.meta["episode_steps"] == 600
    assert ds.meta["dataset_id"] == "radt/maze/random-1200-ep600-v0"
    # one walk: each step follows the last, no reset inside an episode (the ball moves a little a step)
    jumps = np.linalg.norm(np.diff(ds.states[0, :601, :2], axis=0), axis=-1)
    assert jumps.max() < 0.2
    # the env's own length is the ordinary dataset, byte for byte
    a = C.collect("maze", steps=600, out=tmp_path / "a", workers=1, progress=False, episode_steps=300)
    b = C.collect("maze", steps=600, out=tmp_path / "b", workers=1, progress=False)
    assert a.meta["dataset_id"] == b.meta["dataset_id"] and "episode_steps" not in a.meta
    np.testing.assert_array_equal(a.states, b.states)
    with pytest.raises(DatasetError, match="episode-steps: 0"):
        C.collect("maze", steps=600, out=tmp_path / "c", workers=1, progress=False, episode_steps=0)
    with pytest.raises(DatasetError, match="one walk"):
        C.collect("cardio", steps=60, out=tmp_path / "d", workers=1, progress=False, episode_steps=10)
