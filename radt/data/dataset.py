"""Random-policy episode datasets on disk: a folder of memory-mappable .npy arrays plus meta.json.

    data/fetch/
      meta.json          env id and kwargs, state bounds, seed, versions, dataset_id, shapes
      states.npy         (E, T+1, d_s) float32   T+1 observations per episode, as Minari keeps them
      actions.npy        (E, T, d_a) float32, or (E, T) int64 for discrete actions
      lengths.npy        (E,) int64              real steps of each episode (rows are right-padded)
      terminations.npy   (E, T) bool             the task ended (success), kept apart from ...
      truncations.npy    (E, T) bool             ... the time limit, as Minari does

Why numpy and not Minari's HDF5: drawing 256 episodes from a 2M-step dataset takes about 0.5 ms from
these arrays against about 0.4 s from HDF5 (measured here), and a training step draws a batch every
few milliseconds. `export_minari` writes the same episodes for users of that ecosystem.

A folder is written under a temporary name and renamed into place, so an interrupted write never
leaves a folder that loads as complete; `load` also checks `meta.json`'s "complete" flag and shapes.
"""

from __future__ import annotations

import json
import shutil
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radt.envs import ReachAvoidSpec, spec as env_spec
from radt.io import fsync_dir, write_json

FORMAT = "radt-dataset"
VERSION = 1
ARRAYS = ("states", "actions", "lengths", "terminations", "truncations")


class DatasetError(ValueError):
    """A dataset folder that is missing, incomplete or inconsistent."""


def read_meta(path: str | Path) -> dict[str, Any]:
    """A dataset folder's meta.json as a dict, or a DatasetError in one line: a folder or link where the
    file should be, an unreadable or non-UTF-8 file, text that is not JSON or JSON that is not an object.
    Dataset.load reads it so, and `collect --overwrite` checks with it that it replaces a dataset."""
    meta_path = Path(path) / "meta.json"
    if meta_path.is_symlink() or not meta_path.is_file():
        raise DatasetError(f"{meta_path}: not a regular file (a dataset's meta.json is one)")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise DatasetError(f"{meta_path}: cannot be read ({type(e).__name__}: {e})") from None
    except json.JSONDecodeError as e:
        raise DatasetError(f"{meta_path}: not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise DatasetError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    return meta


@dataclass
class Dataset:
    states: np.ndarray
    actions: np.ndarray
    lengths: np.ndarray
    terminations: np.ndarray
    truncations: np.ndarray
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def spec(self) -> ReachAvoidSpec:
        return env_spec(self.meta["env"])

    def __len__(self) -> int:
        return int(self.states.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.lengths.sum())

    @property
    def horizon(self) -> int:
        """T: the padded number of steps per episode row."""
        return int(self.actions.shape[1])

    # -- io ------------------------------------------------------------------------------------
    def save(self, path: str | Path, overwrite: bool = False) -> Path:
        """Write atomically: build `<path>.tmp-<id>/`, then rename it to `path`."""
        path = Path(path)
        self.check()
        if path.exists() and not overwrite:
            raise DatasetError(f"{path}: already exists (pass overwrite=True or choose another --out)")
        tmp = path.with_name(f"{path.name}.tmp-{uuid.uuid4().hex[:8]}")
        tmp.mkdir(parents=True)
        try:
            for name in ARRAYS:
                np.save(tmp / f"{name}.npy", np.ascontiguousarray(getattr(self, name)))
            meta = dict(self.meta)
            meta.update(
                format=FORMAT,
                version=VERSION,
                complete=True,
                episodes=len(self),
                steps=self.n_steps,
                shapes={n: list(getattr(self, n).shape) for n in ARRAYS},
            )
            write_json(tmp / "meta.json", meta)
            fsync_dir(tmp)
            if path.exists():
                old = path.with_name(f"{path.name}.old-{uuid.uuid4().hex[:8]}")
                path.rename(old)
                tmp.rename(path)
                shutil.rmtree(old)
            else:
                tmp.rename(path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        self.meta = meta
        return path

    @classmethod
    def load_for(cls, path: str | Path, env: str, collect: str) -> "Dataset":
        """A training run's dataset (RADT's and the baselines'): the folder at `path` holding `env`'s data,
        refused before any run folder exists: a missing folder names `collect`, the command that makes
        it; another env's data is a ConfigError."""
        from radt.config import ConfigError

        if not Path(path).is_dir():
            raise FileNotFoundError(
                f"data.path {path}: no such dataset folder; collect it with `{collect}` (or point data.path=... at one)"
            )
        ds = cls.load(path)
        if ds.spec.name != env:
            raise ConfigError(f"data.path {path} holds {ds.spec.name!r} data but env.name={env!r}")
        return ds

    @classmethod
    def load(cls, path: str | Path, mmap: bool = True) -> "Dataset":
        path = Path(path)
        meta_path = path / "meta.json"
        if not path.is_dir():
            raise DatasetError(f"{path}: no such dataset folder (make one with `radt-lab collect ENV --out {path}`)")
        if not meta_path.exists():
            raise DatasetError(f"{path}: no meta.json, so not a complete radt dataset (an interrupted collect?)")
        meta = read_meta(path)
        if meta.get("format") != FORMAT or not meta.get("complete"):
            raise DatasetError(
                f"{path}: meta.json does not describe a complete {FORMAT} (format={meta.get('format')!r})"
            )
        arrays = {}
        for name in ARRAYS:
            f = path / f"{name}.npy"
            if not f.exists():
                raise DatasetError(f"{path}: missing {name}.npy")
            try:
                arrays[name] = np.load(f, mmap_mode="r" if mmap else None)
            except ValueError as e:
                raise DatasetError(f"{f}: unreadable ({e})") from None
            if list(arrays[name].shape) != meta["shapes"][name]:
                raise DatasetError(
                    f"{f}: shape {list(arrays[name].shape)} does not match meta.json's {meta['shapes'][name]}"
                )
        ds = cls(meta=meta, **arrays)
        ds.check()
        return ds

    def check(self) -> None:
        e, t1, d = self.states.shape
        if self.actions.shape[:2] != (e, t1 - 1):
            raise DatasetError(f"actions shape {self.actions.shape} does not fit states {self.states.shape}")
        for name in ("terminations", "truncations"):
            if getattr(self, name).shape != (e, t1 - 1):
                raise DatasetError(f"{name} shape {getattr(self, name).shape}, expected {(e, t1 - 1)}")
        if self.lengths.shape != (e,):
            raise DatasetError(f"lengths shape {self.lengths.shape}, expected {(e,)}")
        if d != self.spec.state_dim:
            raise DatasetError(f"state size {d} does not match env {self.meta['env']!r} ({self.spec.state_dim})")

    # -- views ---------------------------------------------------------------------------------
    def valid_states(self) -> np.ndarray:
        """All real observations, (N, d_s): for statistics and coverage."""
        t = np.arange(self.states.shape[1])
        mask = t[None, :] <= self.lengths[:, None]
        return np.asarray(self.states)[mask]

    def state_stats(self) -> tuple[np.ndarray, np.ndarray]:
        """Mean and std over real observations; std floored so constant dims don't blow up."""
        s = self.valid_states().astype(np.float64)
        return s.mean(0).astype(np.float32), np.maximum(s.std(0), 1e-2).astype(np.float32)

    def info(self) -> dict[str, Any]:
        s = self.valid_states()
        lo, hi = self.spec.state_low, self.spec.state_high
        inside = np.all((s >= lo) & (s <= hi), axis=1).mean()
        cov = coverage(self, bins=10)
        return {
            "path": self.meta.get("path"),
            "dataset_id": self.meta.get("dataset_id"),
            "env": self.meta.get("env"),
            "episodes": len(self),
            "steps": self.n_steps,
            "length_min": int(self.lengths.min()),
            "length_mean": float(self.lengths.mean()),
            "length_max": int(self.lengths.max()),
            "terminations": int(np.asarray(self.terminations).sum()),
            "truncations": int(np.asarray(self.truncations).sum()),
            "state_min": s.min(0).tolist(),
            "state_max": s.max(0).tolist(),
            "within_declared_bounds": float(inside),
            "coverage": cov,
            "seed": self.meta.get("seed"),
        }


def coverage(ds: Dataset, bins: int = 10) -> dict[str, Any]:
    """How much of the box dimensions the data visits: the fraction of occupied grid cells.

    Continuous envs: a `bins`-per-axis grid over spec bounds of box_dims. Cardio: distinct states
    out of 2^15.
    """
    s = ds.valid_states()
    sp = ds.spec
    if sp.discrete:
        distinct = np.unique(s.astype(np.uint8), axis=0).shape[0]
        return {"distinct_states": int(distinct), "of": 2**sp.state_dim, "fraction": distinct / 2**sp.state_dim}
    dims = list(sp.box_dims)
    lo, hi = sp.state_low[dims], sp.state_high[dims]
    idx = np.clip(((s[:, dims] - lo) / (hi - lo) * bins).astype(np.int64), 0, bins - 1)
    flat = np.ravel_multi_index(idx.T, (bins,) * len(dims))
    occupied = np.unique(flat).size
    return {
        "grid": f"{bins}^{len(dims)} over dims {dims}",
        "occupied_cells": int(occupied),
        "fraction": occupied / bins ** len(dims),
    }


def format_info(info: dict[str, Any]) -> str:
    f = lambda xs: "[" + ", ".join(f"{x:.3g}" for x in xs) + "]"  # noqa: E731
    cov = info["coverage"]
    cov_s = (
        f"{cov['distinct_states']} distinct states of {cov['of']} ({cov['fraction']:.2%})"
        if "distinct_states" in cov
        else f"{cov['occupied_cells']} cells of {cov['grid']} ({cov['fraction']:.1%})"
    )
    return "\n".join(
        [
            f"dataset      {info['dataset_id']}  ({info['path']})",
            f"env          {info['env']}   seed {info['seed']}",
            f"episodes     {info['episodes']:,}",
            f"steps        {info['steps']:,}",
            f"lengths      min {info['length_min']}  mean {info['length_mean']:.1f}  max {info['length_max']}",
            f"ends         {info['terminations']:,} terminations, {info['truncations']:,} truncations",
            f"state min    {f(info['state_min'])}",
            f"state max    {f(info['state_max'])}",
            f"in bounds    {info['within_declared_bounds']:.2%} of states inside the env's declared bounds",
            f"coverage     {cov_s}",
        ]
    )


def export_minari(ds: Dataset, dataset_id: str | None = None) -> str:
    """Write the episodes as a Minari dataset (needs `pip install minari`)."""
    try:
        import minari
        from minari.data_collector import EpisodeBuffer
    except ImportError:
        raise DatasetError("export-minari needs the minari package: pip install 'minari>=0.5'") from None
    import gymnasium as gym

    dataset_id = dataset_id or ds.meta["dataset_id"]
    buffers = []
    for i in range(len(ds)):
        n = int(ds.lengths[i])
        buffers.append(
            EpisodeBuffer(
                id=i,
                observations=np.asarray(ds.states[i, : n + 1]),
                actions=np.asarray(ds.actions[i, :n]),
                rewards=np.zeros(n, np.float32),  # RADT is reward-free: no reward was ever computed
                terminations=np.asarray(ds.terminations[i, :n]),
                truncations=np.asarray(ds.truncations[i, :n]),
                infos={},
            )
        )
    import warnings

    env = gym.make(ds.meta["env_id"], **ds.meta.get("env_kwargs", {}))
    with warnings.catch_warnings():  # minari's recommendations (author email, permalink) are not errors
        warnings.simplefilter("ignore", UserWarning)
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id,
            buffer=buffers,
            env=env,
            eval_env=ds.meta["env_id"],
            algorithm_name="uniform-random",
            author="radt-lab",
            description=f"radt-lab random-policy dataset {dataset_id} (no rewards: RADT is reward-free)",
        )
    return dataset_id
