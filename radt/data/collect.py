"""Random-policy data collection: uniform random actions, whole episodes per worker, written as shards.

    collect("fetch", steps=2_000_000, out="data/fetch", seed=0, workers=2)     # any name in radt.envs.names()

Why whole episodes per worker: stepping one vector env across processes pays inter-process traffic on
every step (gymnasium's AsyncVectorEnv with 2 workers ran at 0.96x one process on FetchReach here); a
worker that runs a shard of episodes alone and sends back arrays pays it once per shard.

Determinism: episode i is seeded from SeedSequence(seed, spawn_key=(i,)), so the bytes depend on the
seed only, not on the number of workers or on the order shards finish.

Resumable: finished shards live in `<out>.partial/`; a rerun with the same env and seed skips them
(also with another --steps: a shard depends only on its episode indices). The final folder appears
only when every shard is done (Dataset.save renames it into place).

Impassable (`impassable=True`, `radt-lab collect fetch|maze --impassable`; Cao et al.'s setting, not
the paper's): a solid obstacle changes the trajectories, so it has to be there while collecting, unlike
the paper's passable regions, which are drawn onto the data afterwards. Each episode then runs among
the regions the env's own reset draws (fetch: one box of the default width; maze: one circle), made
solid, and their centres are kept in meta.json ("avoid_regions"), which radt.baselines.task reads
instead of drawing new ones.

`episode_steps` (ours; issue #24): episodes of that many steps instead of the env's max_episode_steps
(its time limit, e.g. maze's 300), so that hindsight goals can lie further along one walk than an
episode of the env reaches (a model with `model.context_len` sees a window of such a walk and the
goal at its end). The dataset says so in its id (`random-1m-ep3000-v0`) and meta.json.

An env whose registry entry says `collection="walk"` (cardiogenesis, as the paper collects it) gets one
random walk of `steps` steps instead (no resets), split into max_episode_steps-step trajectories
(appendix C.2). A walk is sequential, so it runs in one process (cardio's 60k steps take seconds).
"""

from __future__ import annotations

import json
import multiprocessing as mp
import shutil
import time
from pathlib import Path
from typing import Callable

import numpy as np

from radt.data.dataset import FORMAT, Dataset, DatasetError, read_meta
from radt.envs import entry as env_entry, names, spec as env_spec
from radt.io import atomic_write, package_versions, write_json

SHARD_EPISODES = 200


def episode_seed(seed: int, episode: int) -> int:
    return int(np.random.SeedSequence(seed, spawn_key=(episode,)).generate_state(1)[0])


def dataset_id(env: str, steps: int, impassable: bool = False, episode_steps: int | None = None) -> str:
    """Minari-style id: radt/fetch/random-2m-v0 (impassable: radt/fetch/random-impassable-2m-v0; episodes
    of another length than the env's: radt/maze/random-1m-ep3000-v0)."""
    if steps % 1_000_000 == 0:
        size = f"{steps // 1_000_000}m"
    elif steps % 1000 == 0:
        size = f"{steps // 1000}k"
    else:
        size = str(steps)
    episodes = f"-ep{episode_steps}" if episode_steps else ""
    return f"radt/{env}/random-{'impassable-' if impassable else ''}{size}{episodes}-v0"


def _make_env(name: str, impassable: bool = False, episode_steps: int | None = None):
    # registers radt's own envs in a spawned worker; an env registered elsewhere (a test's) is known
    # only to the process that registered it, so collect it with workers=1
    import radt.envs

    kwargs = {"impassable": True} if impassable else {}  # the default env exactly as before the option
    if episode_steps:
        kwargs["max_episode_steps"] = int(episode_steps)  # gymnasium's TimeLimit at that length
    return radt.envs.make(name, terminate_on_success=False, disable_env_checker=True, **kwargs)


def _regions(env) -> tuple[np.ndarray, float]:
    """The episode's avoid-region centres (n, k) and their size (fetch: the box's edge, maze: the
    circle's radius), as the env drew them at reset."""
    task = env.unwrapped.task()
    if "avoid_centers" in task:  # fetch
        return np.asarray(task["avoid_centers"], np.float32), float(env.unwrapped.box_width)  # drawn at this width
    return np.asarray(task["avoid_centroids"], np.float32), float(task["avoid_radius"])


def _run_shard(args) -> tuple[int, dict[str, np.ndarray]]:
    """Roll out episodes [first, first + count) with uniform random actions (impassable: among the
    solid regions each reset draws, whose centres and sizes come back as "regions", "region_sizes")."""
    name, seed, first, count, impassable, episode_steps = args
    sp = env_spec(name)
    env = _make_env(name, impassable, episode_steps)
    T = episode_steps or sp.max_episode_steps
    states = np.zeros((count, T + 1, sp.state_dim), np.float32)
    actions = np.zeros((count, T, sp.action_dim), np.float32)
    lengths = np.zeros(count, np.int64)
    term = np.zeros((count, T), bool)
    trunc = np.zeros((count, T), bool)
    low, high = env.action_space.low, env.action_space.high
    regions, sizes = [], []
    for j in range(count):
        s = episode_seed(seed, first + j)
        rng = np.random.default_rng(s)
        obs, _ = env.reset(seed=s)
        states[j, 0] = obs
        if impassable:
            c, size = _regions(env)
            regions.append(c)
            sizes.append(size)
        for t in range(T):
            a = rng.uniform(low, high).astype(np.float32)
            obs, _, terminated, truncated, _ = env.step(a)
            actions[j, t] = a
            states[j, t + 1] = obs
            if terminated or truncated:
                term[j, t], trunc[j, t] = terminated, truncated
                break
        lengths[j] = t + 1
    env.close()
    out = dict(states=states, actions=actions, lengths=lengths, terminations=term, truncations=trunc)
    if impassable:
        out.update(regions=np.stack(regions), region_sizes=np.asarray(sizes, np.float64))
    return first, out


def _random_walk(name: str, steps: int, seed: int, progress: Callable[[int], None]) -> dict[str, np.ndarray]:
    """One walk of uniform random (discrete) actions, never reset, cut into max_episode_steps-step pieces."""
    sp = env_spec(name)
    env = _make_env(name).unwrapped  # no TimeLimit: one walk, never reset
    T = sp.max_episode_steps
    n_ep = steps // T
    if n_ep == 0:
        raise DatasetError(f"--steps {steps}: {name} needs at least {T} steps (one {T}-step trajectory)")
    rng = np.random.default_rng(episode_seed(seed, 0))
    obs, _ = env.reset(seed=episode_seed(seed, 0))
    walk = np.zeros((n_ep * T + 1, sp.state_dim), np.float32)
    acts = rng.integers(0, sp.action_dim, size=n_ep * T)
    walk[0] = obs
    for t in range(n_ep * T):
        obs, *_ = env.step(int(acts[t]))
        walk[t + 1] = obs
        if (t + 1) % 1000 == 0:
            progress(1000)
    progress(n_ep * T % 1000)
    # Trajectory j is walk[jT : jT + T + 1]: consecutive trajectories share their boundary state.
    idx = np.arange(n_ep)[:, None] * T + np.arange(T + 1)[None, :]
    return dict(
        states=walk[idx],
        actions=acts.reshape(n_ep, T).astype(np.int64),
        lengths=np.full(n_ep, T, np.int64),
        terminations=np.zeros((n_ep, T), bool),
        truncations=np.eye(T, dtype=bool)[np.full(n_ep, T - 1)],  # each piece ends by the T-step cut
    )


def collect(
    env: str,
    steps: int | None = None,
    out: str | Path | None = None,
    seed: int = 0,
    workers: int = 2,
    progress: bool = True,
    overwrite: bool = False,
    shard_episodes: int = SHARD_EPISODES,
    impassable: bool = False,
    episode_steps: int | None = None,
) -> Dataset:
    sp = env_spec(env)
    env = sp.name
    steps = sp.default_steps if steps is None else int(steps)
    if steps <= 0:
        raise DatasetError(f"--steps must be positive, got {steps}")
    if not isinstance(impassable, bool):
        raise DatasetError(f"impassable: expected True or False, got {impassable!r}")
    if impassable and not env_entry(env).baseline_regions:  # Cao's solid obstacles are the baselines' regions
        solid = [n for n in names() if env_entry(n).baseline_regions]
        raise DatasetError(f"--impassable: {env} has no obstacles to make solid ({' and '.join(solid)} have)")
    if workers < 1:
        raise DatasetError(f"--workers must be >= 1, got {workers}")
    if episode_steps is not None:
        if isinstance(episode_steps, bool) or not isinstance(episode_steps, int) or episode_steps < 1:
            raise DatasetError(f"--episode-steps: {episode_steps!r}; expected an integer >= 1")
        if env_entry(env).collection == "walk":
            raise DatasetError(f"--episode-steps: {env} is collected as one walk cut into its episodes")
        if episode_steps == sp.max_episode_steps:
            episode_steps = None  # the env's own length: the dataset as it always was
    out = Path(out or f"data/{env}")
    if out.exists() and not overwrite:
        raise DatasetError(f"{out}: already exists; choose another --out or remove it")
    if out.exists() or out.is_symlink():
        _check_replaceable(out)
    bar = _progress_bar(steps, f"collect {env}", progress)
    t0 = time.time()
    if env_entry(env).collection == "walk":
        arrays = _random_walk(env, steps, seed, bar.update)
    else:
        arrays = _collect_shards(env, steps, out, seed, workers, bar, shard_episodes, impassable, episode_steps)
    bar.close()
    regions = _regions_meta(env, arrays) if impassable else None
    meta = {
        "env": env,
        "env_id": sp.env_id,
        "env_kwargs": {"terminate_on_success": False, **({"impassable": True} if impassable else {})},
        "dataset_id": dataset_id(env, steps, impassable, episode_steps),
        **({"episode_steps": episode_steps} if episode_steps else {}),
        "policy": "uniform-random",
        "seed": seed,
        "requested_steps": steps,
        "state_low": sp.state_low.tolist(),
        "state_high": sp.state_high.tolist(),
        "box_dims": list(sp.box_dims),
        "versions": package_versions(),
        "collect_seconds": round(time.time() - t0, 2),
        "path": str(out),
    }
    if regions is not None:
        meta["avoid_regions"] = regions
    ds = Dataset(meta=meta, **arrays)
    ds.save(out, overwrite=overwrite)
    shutil.rmtree(_partial_dir(out), ignore_errors=True)
    return Dataset.load(out)


def _check_replaceable(out: Path) -> None:
    """--overwrite replaces a dataset, never whatever folder or file happens to be at --out: a real
    folder (not a link) whose meta.json is a regular file that reads as a radt dataset's (its format)."""
    why = None
    if out.is_symlink() or not out.is_dir():
        why = "not a folder" if not out.is_symlink() else "a symlink"
    else:
        try:
            fmt = read_meta(out).get("format")
            if fmt != FORMAT:
                why = f"its meta.json is not a radt dataset's (format {fmt!r}, expected {FORMAT!r})"
        except DatasetError as e:
            why = f"no dataset's meta.json ({e})"
    if why is not None:
        raise DatasetError(
            f"{out}: exists and is not a radt dataset: {why}; --overwrite only replaces a dataset "
            "folder: choose another --out or remove it yourself"
        )


def _regions_meta(env: str, arrays: dict[str, np.ndarray]) -> dict:
    """Take the shards' regions out of `arrays` (a Dataset holds episodes only) into meta.json's
    "avoid_regions": one (n, k) set of centres per episode, in episode order. In meta.json rather than
    a file beside the arrays so that a loaded Dataset carries them wherever it came from; 9
    significant digits give back the float32 values exactly."""
    centres = arrays.pop("regions")
    sizes = arrays.pop("region_sizes")
    if not np.all(sizes == sizes[0]):  # one size per dataset: the env's default, never varied here
        raise DatasetError(f"impassable: the episodes' regions differ in size ({np.unique(sizes).tolist()})")
    boxes = env_entry(env).baseline_regions == "box"  # else circles (the regions the baselines read back)
    size_key = "width" if boxes else "radius"
    return {
        "solid": True,
        "drawn_by": "the env's reset (its own sampler), with the obstacles solid during collection",
        "kind": "box centres (x, y, z)" if boxes else "circle centres (x, y)",
        size_key: float(sizes[0]),
        "shape": list(centres.shape),
        "centres": [[[float(f"{v:.9g}") for v in c] for c in ep] for ep in centres],
    }


def _partial_dir(out: Path) -> Path:
    return out.with_name(out.name + ".partial")


def _collect_shards(
    env: str,
    steps: int,
    out: Path,
    seed: int,
    workers: int,
    bar,
    shard_episodes: int,
    impassable: bool = False,
    episode_steps: int | None = None,
) -> dict[str, np.ndarray]:
    sp = env_spec(env)
    T = episode_steps or sp.max_episode_steps
    n_ep = -(-steps // T)  # whole episodes: at least `steps` transitions
    partial = _partial_dir(out)
    # A shard's episodes depend only on their indices and the seed, not on the total: a collection
    # of another length (longer, or cut short) reuses the shards it shares with this one.
    plan = {"env": env, "seed": seed, "shard_episodes": shard_episodes}
    if impassable:  # only then, so a passable collection's plan is what it always was
        plan["impassable"] = True
    if episode_steps:
        plan["episode_steps"] = int(episode_steps)
    partial.mkdir(parents=True, exist_ok=True)
    plan_file = partial / "plan.json"
    if plan_file.exists():
        old = json.loads(plan_file.read_text())
        old.pop("steps", None)  # written by earlier versions; shards never depended on it
        if old != plan:
            raise DatasetError(
                f"{partial}: holds shards of another collection {old}; remove it or repeat those arguments"
            )
    else:
        write_json(plan_file, plan)
    jobs, shards = [], {}
    for first in range(0, n_ep, shard_episodes):
        f = partial / f"shard-{first:08d}.npz"
        if f.exists():
            shards[first] = f
            bar.update(min(shard_episodes, n_ep - first) * T)
        else:
            jobs.append((env, seed, first, min(shard_episodes, n_ep - first), impassable, episode_steps))

    def save(first, arrays):
        f = partial / f"shard-{first:08d}.npz"
        atomic_write(f, lambda fh: np.savez(fh, **arrays))
        shards[first] = f
        bar.update(int(arrays["lengths"].sum()))

    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            save(*_run_shard(job))
    else:
        with mp.get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            for first, arrays in pool.imap_unordered(_run_shard, jobs):
                save(first, arrays)
    parts = [np.load(shards[k]) for k in sorted(shards)]
    return {name: np.concatenate([p[name] for p in parts]) for name in parts[0].files}


def _progress_bar(total: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(
        total=total, desc=desc, unit="step", unit_scale=True, disable=not enabled, dynamic_ncols=True, smoothing=0.1
    )
