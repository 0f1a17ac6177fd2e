import subprocess
import sys

import numpy as np
import pytest

from radt.data.dataset import Dataset, DatasetError


def _toy(E=5, T=4, d=4, seed=0):
    rng = np.random.default_rng(seed)
    return Dataset(
        states=rng.normal(size=(E, T + 1, d)).astype(np.float32),
        actions=rng.uniform(-1, 1, (E, T, 2)).astype(np.float32),
        lengths=np.full(E, T, np.int64),
        terminations=np.zeros((E, T), bool),
        truncations=np.eye(T, dtype=bool)[np.full(E, T - 1)],
        meta={"env": "maze", "dataset_id": "radt/maze/test-v0"},
    )


def test_round_trip(tmp_path):
    ds = _toy()
    ds.save(tmp_path / "d")
    back = Dataset.load(tmp_path / "d")
    for name in ("states", "actions", "lengths", "terminations", "truncations"):
        np.testing.assert_array_equal(getattr(back, name), getattr(ds, name))
    assert isinstance(back.states, np.memmap)  # memory-mapped, not read whole
    assert back.meta["complete"] and back.meta["episodes"] == 5 and back.spec.name == "maze"
    assert back.info()["steps"] == 20


def test_refuses_to_overwrite(tmp_path):
    _toy().save(tmp_path / "d")
    with pytest.raises(DatasetError, match="already exists"):
        _toy().save(tmp_path / "d")


def test_interrupted_write_leaves_nothing_loadable(tmp_path):
    # A writer killed mid-save: only a .tmp-* folder may remain, and the target does not load.
    code = f"""
import numpy as np, os
import radt.data.dataset as D
real = np.save
def slow_save(path, arr):
    real(path, arr)
    if str(path).endswith('actions.npy'):
        os.kill(os.getpid(), 9)
D.np.save = slow_save
ds = D.Dataset(states=np.zeros((3, 5, 4), np.float32), actions=np.zeros((3, 4, 2), np.float32),
               lengths=np.full(3, 4), terminations=np.zeros((3, 4), bool), truncations=np.zeros((3, 4), bool),
               meta={{"env": "maze"}})
ds.save({str(tmp_path / "d")!r})
"""
    r = subprocess.run([sys.executable, "-c", code])
    assert r.returncode != 0
    assert not (tmp_path / "d").exists()
    assert any(p.name.startswith("d.tmp-") for p in tmp_path.iterdir())
    with pytest.raises(DatasetError, match="no such dataset"):
        Dataset.load(tmp_path / "d")


def test_incomplete_or_foreign_folders(tmp_path):
    (tmp_path / "a").mkdir()
    with pytest.raises(DatasetError, match="no meta.json"):
        Dataset.load(tmp_path / "a")
    (tmp_path / "a" / "meta.json").write_text("{not json")
    with pytest.raises(DatasetError, match="not valid JSON"):
        Dataset.load(tmp_path / "a")
    _toy().save(tmp_path / "b")
    np.save(tmp_path / "b" / "states.npy", np.zeros((2, 2, 4), np.float32))  # corrupted by hand
    with pytest.raises(DatasetError, match="does not match"):
        Dataset.load(tmp_path / "b")


def test_batch_of_128_is_array_indexing(tmp_path):
    ds = _toy(E=4000, T=50, d=10 - 6)
    ds.save(tmp_path / "big")
    big = Dataset.load(tmp_path / "big")
    idx = np.random.default_rng(0).integers(0, len(big), 128)
    batch = big.states[idx]
    assert batch.shape == (128, 51, 4)
    np.testing.assert_array_equal(batch, ds.states[idx])
