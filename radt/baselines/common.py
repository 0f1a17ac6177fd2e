"""What every baseline shares: its config sections, its checkpoint file, its policy (radt.evaluate's
PolicyLike; `load_policy` builds it from a checkpoint as the class its algorithm names, the one path
both training-time evaluation and `radt-lab baseline eval` take), and the run folder it trains into,
which is radt's (radt/runs/rundir.py): config.yaml, run.json, status.json, metrics.jsonl, checkpoints/step-*.pt,
chosen.json by the same selection rule, model.pt. So `radt-lab runs` lists a baseline run beside RADT
runs, and its MNC and SR come from the same rollouts (radt.evaluate.evaluate_setting, episode seeds and all).

A baseline is retrained per setting (the paper's Tables 1-2): a run knows one setting, `env.n_avoid`
(maze) or `env.box_width` (fetch), and is evaluated on that setting only.
"""

from __future__ import annotations

import dataclasses
import random
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, ClassVar

import numpy as np
import torch
from omegaconf import OmegaConf

from radt import runs
from radt.baselines import envs as baseline_envs
from radt.baselines.nets import Actor
from radt.baselines.task import BaselineData, BaselineTask, augment, centres_from_boxes, stored_centres
from radt.config import ConfigError, load_structured
from radt.data.dataset import Dataset
from radt.envs import DEFAULT_BASELINE_ENV
from radt.evaluate import evaluate_setting, markdown_table, resolve_checkpoint
from radt.io import torch_save, write_json
from radt.policy import read_checkpoint_file

CHECKPOINT_FORMAT = "radt-baseline-checkpoint"
CHECKPOINT_VERSION = 1


# -- config sections (each algorithm composes these with its own section) ---------------------------


@dataclass
class EnvSection:
    name: str = DEFAULT_BASELINE_ENV  # one of radt.baselines.envs(): maze | fetch
    n_avoid: int = 1  # maze: circles in the augmented state (retrain per count)
    box_width: float = 0.16  # fetch: the cube the cost counts (retrain per width)
    # Cao et al.'s setting, not the paper's: solid obstacles, in the data (radt-lab collect --impassable)
    # and in the evaluation env
    impassable: bool = False

    def task(self) -> BaselineTask:
        if self.name not in baseline_envs():
            raise ConfigError(f"env.name: {self.name!r}; the baselines run on {' or '.join(baseline_envs())}")
        try:
            return BaselineTask(self.name, n_avoid=self.n_avoid, box_width=self.box_width, impassable=self.impassable)
        except ValueError as e:
            raise ConfigError(f"env.{e}") from None


@dataclass
class DataSection:
    path: str = "data/maze"  # a radt dataset (radt-lab collect)
    obstacle_seed: int = 0  # seeds the per-episode regions drawn onto the dataset


@dataclass
class TrainSection:
    steps: int = 20_000  # gradient updates (Cao: 500 epochs x 20 cycles x 20 batches = 200k)
    batch_size: int = 512  # paper appendix C / Cao
    seed: int = 0
    threads: int = 1  # torch intra-op threads (0: torch's default)
    log_every: int = 200
    ckpt_every: int = 2_000  # each checkpoint is evaluated on the run's setting
    eval_episodes: int = 60
    max_minutes: float = 0.0  # > 0: stop (checkpointing) after this long

    def check(self) -> None:
        for name in ("steps", "batch_size", "log_every", "ckpt_every", "eval_episodes"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"train.{name}: expected an integer >= 1, got {v!r}")
        if self.threads < 0 or self.max_minutes < 0:
            raise ConfigError(
                f"train.threads / train.max_minutes: expected >= 0, got {self.threads!r} / {self.max_minutes!r}"
            )


@dataclass
class RunSection:
    root: str = "recordings"
    name: str = ""
    preset: str = ""


@dataclass
class BaselineConfig:
    """The sections every baseline has; an algorithm's Config adds its own section, named as the
    algorithm (`wgcsl: WGCSLSection`), and sets ALGO."""

    ALGO: ClassVar[str] = ""
    algo: str = ""
    env: EnvSection = field(default_factory=EnvSection)
    data: DataSection = field(default_factory=DataSection)
    train: TrainSection = field(default_factory=TrainSection)
    run: RunSection = field(default_factory=RunSection)

    def check(self) -> None:
        if self.algo != self.ALGO:
            raise ConfigError(f"algo: {self.algo!r}; this config is for {self.ALGO!r}")
        self.env.task()
        getattr(self, self.ALGO).check()
        self.train.check()


def load_config(cls, path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()):
    """Dataclass `cls` defaults <- YAML <- `key=value` overrides (radt.config.load_structured, as radt's
    own config loads); `cls.check()` then checks the values."""
    cfg = load_structured(cls, path, overrides)
    cfg.check()
    return cfg


def train_file(load: Callable, train: Callable, config: str | Path | None, overrides=(), progress: bool = True) -> Path:
    """An algorithm's CLI entry: its config from `config` (its stem the preset, unless set) and the
    overrides, then `train(cfg)`."""
    cfg = load(config, list(overrides))
    if not cfg.run.preset and config is not None:
        cfg.run.preset = Path(config).stem
    return train(cfg, progress=progress)


def to_dict(cfg) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def to_yaml(cfg) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


# -- the checkpoint file and the policy -----------------------------------------------------------


def checkpoint_dict(
    algo: str, task: BaselineTask, cfg_dict: dict, step: int, actor: Actor, extra: dict[str, dict] | None = None
) -> dict[str, Any]:
    """Tensors and plain data only (loads with weights_only=True); `actor` is what a policy needs,
    `extra` holds the other networks' state dicts (critics), for inspection and later algorithms."""
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "algo": algo,
        "env": task.env,
        "task": {
            "env": task.env,
            "n_avoid": int(task.n_avoid),
            "box_width": float(task.box_width),
            "impassable": bool(task.impassable),
        },
        "config": cfg_dict,
        "step": int(step),
        "actor_dims": dict(actor.dims),
        "actor": {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()},
        "extra": {name: {k: v.detach().cpu().clone() for k, v in sd.items()} for name, sd in (extra or {}).items()},
    }


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """A baseline checkpoint file as its dict, or a CheckpointError (a ValueError) saying what is wrong."""
    return read_checkpoint_file(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, (), "baseline", "radt-lab baseline train")


def is_baseline_checkpoint(path: str | Path) -> bool:
    """True when `path` (a run directory or a .pt) holds a baseline's checkpoint."""
    try:
        ckpt, _ = resolve_checkpoint(path)
        return torch.load(ckpt, map_location="cpu", weights_only=True).get("format") == CHECKPOINT_FORMAT
    except Exception:
        return False


class GoalPolicy:
    """A baseline's goal-conditioned actor as a radt.evaluate PolicyLike.

    reset(goal (B, d_s), boxes (B, N, 2 d_s), box_mask (B, N), z): the goal's region dims are the
    actor's goal; the boxes' centres are the regions of its augmented state (exactly n_avoid of them,
    in prompt order). z is not read: a baseline has no avoid switch (paper 3).
    act(states (B, d_s)) -> (B, d_a) float32 actions in [-1, 1]."""

    def __init__(self, actor: Actor, task: BaselineTask, algo: str = "", step: int = 0, config: dict | None = None):
        self.actor, self.task, self.algo, self.step = actor.eval(), task, algo, int(step)
        self.config = config or {}
        self._goal = self._centres = None

    @property
    def spec(self):
        return self.task.spec

    @classmethod
    def from_checkpoint(cls, path: str | Path) -> "GoalPolicy":
        """The policy of the checkpoint at `path`, of its algorithm's class (`load_policy`)."""
        return load_policy(path)

    @classmethod
    def from_checkpoint_dict(cls, ckpt: dict[str, Any]) -> "GoalPolicy":
        """This class's policy from a checkpoint dict (an algorithm's Policy overrides it to read its
        other networks from ckpt["extra"])."""
        return cls(
            load_actor(ckpt["actor_dims"], ckpt["actor"]),
            BaselineTask(**ckpt["task"]),
            ckpt.get("algo", ""),
            ckpt.get("step", 0),
            ckpt.get("config"),
        )

    def reset(self, goal, boxes, box_mask=None, z: int = 1):
        goal = np.asarray(goal, np.float32)
        if goal.ndim != 2 or goal.shape[1] != self.task.spec.state_dim:
            raise ValueError(f"goal: expected shape (B, {self.task.spec.state_dim}), got {goal.shape}")
        self._goal = goal[:, list(self.task.region_dims)]
        self._centres = centres_from_boxes(self.task, boxes, box_mask)

    def inputs(self, states, return_attention: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
        """The networks' inputs for act(): the augmented states and the goals, (B, d_aug) and (B, k)."""
        if return_attention:
            raise ValueError(f"return_attention: a {self.algo or 'baseline'} policy is an MLP and has no attention")
        if self._goal is None:
            raise ValueError("act() before reset(): give the policy its goal and avoid regions first")
        obs = augment(self.task, states, self._centres)
        return torch.from_numpy(obs), torch.from_numpy(self._goal)

    @torch.no_grad()
    def act(self, states, return_attention: bool = False):
        return self.actor(*self.inputs(states, return_attention)).numpy()


def load_actor(dims: dict, state: dict) -> Actor:
    actor = Actor(**dims)
    actor.load_state_dict(state)
    return actor


def policy_class(algo: str) -> type[GoalPolicy]:
    """The policy class of a baseline: `radt.baselines.<algo>.Policy` where the algorithm defines one
    (RbSL's switches to its recovery actor), else the plain GoalPolicy."""
    import importlib

    from radt.baselines import ALGOS

    if algo not in ALGOS:  # an unknown name is never imported; its actor is still a goal policy
        return GoalPolicy
    return getattr(importlib.import_module(f"radt.baselines.{algo}"), "Policy", GoalPolicy)


def load_policy(source: str | Path | dict[str, Any]) -> GoalPolicy:
    """A checkpoint (a .pt path, or the dict the training loop just wrote) -> its algorithm's policy.
    The one path from a checkpoint to a policy: training-time evaluation and `radt-lab baseline eval`
    both take it, so they evaluate the same thing."""
    ckpt = source if isinstance(source, dict) else read_checkpoint(source)
    return policy_class(ckpt.get("algo", "")).from_checkpoint_dict(ckpt)


# -- the run folder: start, checkpoint + evaluate, finish -----------------------------------------


def checkpoint_and_evaluate(
    run_dir: Path, ckpt: dict, policy: GoalPolicy, episodes: int, log: runs.MetricsLog, evals: list[dict]
) -> dict[str, Any]:
    """Write checkpoints/step-N.pt, evaluate it on the run's own setting (evaluation seed 0, as radt's
    trainer does), log the eval line, update chosen.json by radt's selection rule."""
    step = ckpt["step"]
    rel = runs.RunDir.checkpoint_name(step)
    torch_save(run_dir / rel, ckpt)
    t0 = time.time()
    s = evaluate_setting(
        policy,
        policy.task.env,
        policy.task.env_options(),
        episodes=episodes,
        seeds=[0],
        env_kwargs=policy.task.env_kwargs() or None,
    )
    ev = {
        "kind": "eval",
        "step": step,
        "checkpoint": rel,
        "mnc": s["mnc"],
        "success_rate": s["success_rate"],
        "setting": s["setting"],
        "episodes": episodes,
        "eval_seconds": round(time.time() - t0, 2),
    }
    log.write(ev)
    evals.append(ev)
    runs.write_chosen(run_dir, evals)
    return ev


def train_run(
    cfg, algo_name: str, make_algo: Callable[[BaselineTask, int, BaselineData], Any], progress: bool = True
) -> Path:
    """The loop every baseline shares: data -> its augmented view -> `algo.update(batch)` for
    cfg.train.steps updates, train lines every log_every, a checkpoint + evaluation every ckpt_every
    (and at a train.max_minutes stop), radt's selection rule at the end. `make_algo(task, action_dim,
    data)` builds the algorithm (`data` is the BaselineData its batches come from, for an algorithm that
    draws batches of its own, as RbSL's recovery policy does): an object with `actor`, `nets` (its
    networks), `set_normalizers(...)`, `update(batch) -> dict of floats`, `extra_state() -> dict` (what
    its checkpoint keeps besides the actor) and `progress(parts) -> dict` (a few figures for the
    progress bar). Each checkpoint is evaluated as the policy `load_policy` builds from it."""
    task = cfg.env.task()
    ds = Dataset.load_for(cfg.data.path, task.env, f"radt-lab collect {task.env} --out {cfg.data.path}")
    try:  # solid-obstacle data and setting go together: checked before a run folder exists
        stored_centres(task, ds)
    except ValueError as e:
        raise ConfigError(f"data.path {cfg.data.path}: {e}") from None
    # the run directory (radt's layout), made once the config and data are known to be good, and
    # written by this process alone (radt.runs.Writer: lock, heartbeat, crashed status), as radt's trainer
    run_dir = runs.create(cfg.run.root, to_dict(cfg), to_yaml(cfg), cfg.run.name)
    with runs.Writer(run_dir, step=0, total_steps=cfg.train.steps, device="cpu", algo=algo_name):
        return _train_loop(cfg, algo_name, make_algo, task, ds, run_dir, progress)


def _train_loop(cfg, algo_name, make_algo, task: BaselineTask, ds, run_dir: Path, progress: bool) -> Path:
    from tqdm import tqdm

    tc = cfg.train
    if tc.threads > 0:
        torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    random.seed(tc.seed)
    rng = np.random.default_rng(tc.seed)
    t0 = time.time()
    data = BaselineData.from_dataset(ds, task, seed=cfg.data.obstacle_seed)
    algo = make_algo(task, ds.spec.action_dim, data)
    algo.set_normalizers(*data.stats())
    log = runs.MetricsLog(runs.RunDir(run_dir).metrics)
    log.write(
        {
            "kind": "info",
            "step": 0,
            "algo": algo_name,
            "obstacle_seconds": round(time.time() - t0, 2),
            "state_dim": task.state_dim,
            "episodes": len(data),
            "parameters": sum(p.numel() for n in algo.nets for p in n.parameters()),
        }
    )
    cfg_d = to_dict(cfg)
    bar = tqdm(
        total=tc.steps,
        desc=f"{algo_name} {run_dir.name}",
        unit="step",
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0,
    )  # the mean training rate, as radt's trainer shows it
    evals: list[dict] = []
    clock = runs.Cadence(tc)  # RADT's trainer's cadence and clock
    step = 0
    try:
        while step < tc.steps:
            parts = algo.update(data.sample(rng, tc.batch_size))
            step += 1
            clock.stepped()
            bar.update(1)
            if clock.log_due(step):
                dt, n = clock.window()
                log.write(
                    {"kind": "train", "step": step, **parts, "steps_per_s": n / dt, "wall_time": clock.wall_time()}
                )
                bar.set_postfix({k: f"{v:.3f}" for k, v in algo.progress(parts).items()})
                runs.set_status(run_dir, "running", step=step)
            out_of_time = clock.out_of_time()
            if clock.checkpoint_due(step):
                t_ckpt = time.time()
                ckpt = checkpoint_dict(algo_name, task, cfg_d, step, algo.actor, algo.extra_state())
                policy = load_policy(ckpt)  # its tensors are clones: training on does not change it
                ev = checkpoint_and_evaluate(run_dir, ckpt, policy, tc.eval_episodes, log, evals)
                chosen = runs.select_checkpoint(evals)
                clock.paused(time.time() - t_ckpt, bar)  # not training: out of the bar's rate and the next steps_per_s
                bar.write(
                    f"step {step}: MNC {ev['mnc']:.4f}  SR {ev['success_rate']:.3f}  (chosen: step {chosen['step']})"
                )
            if out_of_time:
                print(clock.stop_note(step), file=sys.stderr)
                break
    finally:
        bar.close()
    runs.finish(run_dir, evals, step, clock.wall_time())
    return run_dir


# -- `radt-lab baseline eval RUN` (and `radt-lab eval` on a baseline run) ------------------------------


def evaluate_run(
    target: str | Path, episodes: int = 60, seeds=(0,), out: str | Path | None = None, print_table: bool = True
) -> dict[str, Any]:
    """Evaluate a baseline run (its model.pt, else its newest checkpoint) or checkpoint on the setting it
    was trained for; write eval/<suite>-<checkpoint>.json and .md as `radt-lab eval` does, where the
    suite is `in_dist` for the paper's training setting (maze 1 circle, fetch width 0.16), else `trained`."""
    ckpt, run_dir = resolve_checkpoint(target)
    policy = load_policy(ckpt)
    task = policy.task
    t0 = time.time()
    setting = evaluate_setting(
        policy, task.env, task.env_options(), episodes=episodes, seeds=list(seeds), env_kwargs=task.env_kwargs() or None
    )
    sp = task.spec
    # the paper's training setting has passable regions: an impassable run is never in_dist
    suite = "in_dist" if task.env_options()[sp.suite_key] == sp.suite_values[0] and not task.impassable else "trained"
    result = {
        "settings": [setting],
        "env": task.env,
        "suite": suite,
        "prompt": "task",
        "episodes": episodes,
        "seeds": list(seeds),
        "seconds": round(time.time() - t0, 2),
        "algo": policy.algo,
        "checkpoint": str(ckpt),
        "step": policy.step,
    }
    if task.impassable:
        result["impassable"] = True
    out_dir = Path(out) if out else (runs.RunDir(run_dir).eval_dir if run_dir else ckpt.parent / runs.RunDir.EVAL)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = f"{suite}-{ckpt.stem}"
    table = markdown_table(result)
    write_json(out_dir / f"{stem}.json", result)
    from radt.io import atomic_write

    atomic_write(
        out_dir / f"{stem}.md", lambda f: f.write(f"# {policy.algo} {task.env} {suite} — {ckpt}\n\n{table}\n"), mode="w"
    )
    if print_table:
        print(table)
        print(f"\nwrote {out_dir / (stem + '.json')}, {out_dir / (stem + '.md')}")
    return result
