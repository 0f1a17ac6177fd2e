"""Training: relabeled random-policy batches -> RADT, checkpoints every `ckpt_every` steps, each evaluated.

    run_dir = train(load("configs/fetch-small.yaml", ["train.steps=2000"]))
    train(resume="recordings/fetch-small-s0-...")           # continues exactly where it stopped

The whole loop is here, top to bottom (CleanRL-style): data, model, optimiser, schedule, loss,
checkpoint, evaluation, selection. A checkpoint is written atomically, then the trainer state
(model, optimiser, RNGs, batch sampler, evaluations so far) is written atomically beside it, so a
killed run loses at most the work since its last checkpoint and `--resume` replays the same batches.

Checkpoint selection (appendix B.2): the checkpoint with the lowest MNC among those whose SR is within
0.05 of the best SR. Its file is copied to `<run>/model.pt`.
"""

from __future__ import annotations

import json
import random
import sys
import time
from contextlib import nullcontext
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from radt import runs
from radt.config import Config, ConfigError, load, to_dict, to_yaml
from radt.data.dataset import Dataset
from radt.data.relabel import BatchSampler, relabel_examples
from radt.envs import entry as env_entry, spec as env_spec
from radt.evaluate import (
    cardio_protocol,
    episode_seeds,
    evaluate_setting,
    on_path_metrics,
    paired_on_path,
    protocol_metrics,
    resolve_checkpoint,
    trip_metrics,
)
from radt.io import atomic_write, torch_save
from radt.model import RADT
from radt.policy import Policy, read_checkpoint, checkpoint_dict
from radt.record.wiring import train_recorder
from radt.schedules import lr_at

TRAINER_FILE = "trainer.pt"


def resolve_device(name: str) -> torch.device:
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ConfigError("train.device=cuda but no CUDA device is available; use train.device=auto or cpu")
    return torch.device(name)


def to_tensors(batch: dict[str, np.ndarray], device: torch.device) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(np.ascontiguousarray(v)).to(device, non_blocking=True) for k, v in batch.items()}


def _rng_state() -> dict[str, Any]:
    _, keys, pos, has_gauss, cached = np.random.get_state()
    version, internal, gauss_next = random.getstate()
    st = {
        "torch": torch.get_rng_state(),
        "numpy": [keys.tolist(), int(pos), int(has_gauss), float(cached)],
        "python": [version, list(internal), gauss_next],
    }
    if torch.cuda.is_available():
        st["cuda"] = torch.cuda.get_rng_state_all()
    return st


def _set_rng_state(st: dict[str, Any]) -> None:
    torch.set_rng_state(st["torch"])
    keys, pos, has_gauss, cached = st["numpy"]
    np.random.set_state(("MT19937", np.asarray(keys, np.uint32), pos, has_gauss, cached))
    version, internal, gauss_next = st["python"]
    random.setstate((version, tuple(internal), gauss_next))
    if "cuda" in st and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(st["cuda"])


def train(
    cfg: Config | None = None,
    resume: str | Path | None = None,
    progress: bool = True,
    on_checkpoint: Callable[[dict], None] | None = None,
    overrides_on_resume: dict | list[str] | None = None,
) -> Path:
    """Train (or resume) a run; returns its run directory."""
    if resume is not None:
        run_dir = Path(resume)
        cfg, saved = _resume_state(run_dir, overrides_on_resume or {})
    elif cfg is None:
        raise ValueError("train() needs a config or resume=RUN")
    else:
        saved, run_dir = None, None

    ds, init = check_inputs(cfg, resuming=saved is not None)
    sp = ds.spec
    # train.device=cuda on a machine without one, bf16 on a CPU without bf16 units: refused before a run exists
    autocast_context(cfg.train.autocast, resolve_device(cfg.train.device))
    if run_dir is None:  # made only once the config, the data (and init_from) are known to fit
        run_dir = runs.create(cfg.run.root, to_dict(cfg), to_yaml(cfg), cfg.run.name)
    # one writer per run (a second --resume of a run in training is refused, naming it) before any write
    with runs.Writer(run_dir):  # from here on whatever fails, the run's status says so
        if resume is not None:
            atomic_write(run_dir / "config.yaml", lambda f: f.write(to_yaml(cfg)), mode="w")
        else:  # said once, when the run starts (an error before this point stays the one line printed)
            warn_data_size(cfg, ds)
        return _train_run(cfg, run_dir, ds, sp, saved, progress, on_checkpoint, init)


def warn_data_size(cfg: Config, ds) -> None:
    """A preset's data.steps says how much data its results (and times) were made with; another size
    at data.path trains something else without a word, so say it (a warning: smaller data is legitimate
    for a try-out)."""
    have = int(ds.meta.get("steps", ds.n_steps))
    if have != cfg.data.steps:
        print(
            f"warning: data.steps={cfg.data.steps} but {cfg.data.path} holds {have} transitions; the preset's "
            f"numbers assume its own size (collect it with `radt-lab collect {cfg.env.name} --steps "
            f"{cfg.data.steps} --out PATH`, or set data.steps={have} to say this is meant)",
            file=sys.stderr,
        )


def check_inputs(cfg: Config, resuming: bool = False) -> tuple[Dataset, dict | None]:
    """What a run needs before its folder exists: the dataset (present, of the config's env, not
    collected among solid obstacles) and train.init_from's weights; (dataset, init weights | None).
    `radt-lab sweep` runs these for every trial before Ray starts."""
    # a missing folder is told how to make exactly the data this config names
    collect = (
        f"radt-lab collect {cfg.env.name} --steps {cfg.data.steps} --seed {cfg.data.seed} "
        f"--workers {cfg.data.workers} --out {cfg.data.path}"
    )
    ds = Dataset.load_for(cfg.data.path, cfg.env.name, collect)
    sp = ds.spec
    if ds.meta.get("avoid_regions") is not None:  # `collect --impassable`: walks that could not enter the regions
        raise ConfigError(
            f"data.path {cfg.data.path} was collected among solid obstacles (collect --impassable, Cao's "
            "setting for the baselines); RADT learns from passable random-policy data, whose relabelled "
            "boxes the walks may enter: collect one without --impassable"
        )
    init = _init_weights(cfg.train.init_from, cfg, sp) if not resuming and cfg.train.init_from else None
    return ds, init


# model keys an init_from checkpoint may differ in: dropout is a training choice; the action head may be
# replaced (action_bins: its weights are left out and start afresh); its temperature and z_guidance are decoding choices
INIT_MAY_DIFFER = ("dropout", "action_bins", "action_temperature", "z_guidance")


def _init_weights(source: str, cfg: Config, sp) -> dict:
    """train.init_from: the weights of another run's checkpoint, refused unless its env and model
    config are this run's (a mismatched layer would be silently half-loaded otherwise)."""
    try:
        ckpt_path, _ = resolve_checkpoint(source)
    except (FileNotFoundError, ValueError) as e:
        raise ConfigError(f"train.init_from {source!r}: {e}") from None
    ckpt = read_checkpoint(Path(ckpt_path))
    if ckpt["env"] != sp.name:
        raise ConfigError(f"train.init_from {source}: a checkpoint for env {ckpt['env']!r}, this run is {sp.name!r}")
    theirs, ours = ckpt["config"].get("model", {}), to_dict(cfg)["model"]
    defaults = to_dict(Config())["model"]  # a key an older checkpoint lacks had its default there
    theirs = {**defaults, **theirs}
    diff = sorted(k for k in set(theirs) | set(ours) if theirs.get(k) != ours.get(k) and k not in INIT_MAY_DIFFER)
    if diff:
        raise ConfigError(
            f"train.init_from {source}: its model config differs from this run's in "
            + ", ".join(f"model.{k} ({theirs.get(k)!r} there, {ours.get(k)!r} here)" for k in diff)
        )
    weights = dict(ckpt["model"])
    if theirs["action_bins"] != ours["action_bins"]:  # a new action head on the same trunk: it starts afresh
        weights = {k: v for k, v in weights.items() if not k.startswith("action_head.")}
    return weights


def _train_run(
    cfg: Config,
    run_dir: Path,
    ds,
    sp,
    saved: dict | None,
    progress: bool,
    on_checkpoint: Callable[[dict], None] | None,
    init: dict | None = None,
) -> Path:
    """The training of a run whose directory exists: relabel, model, the loop, the final selection."""
    tc = cfg.train
    device = resolve_device(tc.device)
    if tc.threads > 0:
        torch.set_num_threads(tc.threads)
    torch.manual_seed(tc.seed)
    np.random.seed(tc.seed)
    random.seed(tc.seed)

    t_relabel = time.time()
    # compiled graphs want fixed shapes; eager CPU training saves work by padding to the longest row
    sampler = BatchSampler(
        ds,
        sp,
        cfg.relabel,
        seed=cfg.relabel.seed,
        pad_to="dataset" if tc.compile else "batch",
        context_len=cfg.model.context_len,
        with_ahead=tc.box_ahead_weight > 0,
    )
    t_relabel = time.time() - t_relabel

    # -- model and optimiser ------------------------------------------------------------------------
    model = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=ds.horizon, box_dims=sp.box_dims).to(
        device
    )
    mean, std = ds.state_stats()
    model.set_normalizer(torch.from_numpy(mean), torch.from_numpy(std))
    opt = torch.optim.AdamW(model.parameters(), lr=tc.lr, weight_decay=tc.weight_decay)
    step, evals = 0, []
    log = runs.MetricsLog(run_dir / "metrics.jsonl")
    if init is not None:  # every weight but a new action head's (its own initialisation stays)
        model.load_state_dict({**model.state_dict(), **init})
    if saved is not None:
        model.load_state_dict(saved["model"])
        opt.load_state_dict(saved["optimizer"])
        sampler.load_state_dict(saved["sampler"])
        _set_rng_state(saved["rng"])
        step, evals = int(saved["step"]), list(saved["evals"])
    # the log keeps what the trainer state covers, nothing after it: a run killed before its first
    # trainer.pt starts over (-1: no line kept; its info line is written again below)
    torn = log.truncate_after(step if saved is not None else -1)
    if torn:
        print(f"resume: dropped {torn} torn line(s) of metrics.jsonl (a crash cut them short)", file=sys.stderr)
    wall_before = float(saved["wall_time"]) if saved is not None else 0.0
    fwd = torch.compile(model) if (tc.compile and device.type == "cuda") else model
    autocast = autocast_context(tc.autocast, device)
    cfg_d = to_dict(cfg)
    rec = None
    if cfg.record.sinks:  # RunInfo, Scene and relabel samples now; scalars and eval rollouts as they come
        n = cfg.record.relabel_samples
        rec = train_recorder(run_dir, cfg, sp, relabel_examples(ds, sp, cfg.relabel, n=n) if n else None)
    runs.set_status(run_dir, "running", step=step, total_steps=tc.steps, device=str(device))
    if saved is None:
        log.write(
            {
                "kind": "info",
                "step": 0,
                "relabel_seconds": round(t_relabel, 2),
                "parameters": sum(p.numel() for p in model.parameters()),
                "device": str(device),
            }
        )

    from tqdm import tqdm

    # smoothing=0: the rate is the mean over this process's training steps (checkpoint evaluations
    # excluded, see runs.pause_bar), so the ETA is remaining steps / that rate, not the last few updates'
    bar = tqdm(
        total=tc.steps,
        initial=step,
        desc=f"train {run_dir.name}",
        unit="step",
        disable=not progress,
        dynamic_ncols=True,
        smoothing=0,
    )
    clock = runs.Cadence(tc, wall_before)  # when to log, checkpoint and stop; the rate without the pauses
    tokens_window = 0
    try:
        while step < tc.steps:
            # -- one optimisation step ------------------------------------------------------------
            lr = lr_at(
                step,
                scheduler=tc.scheduler,
                lr=tc.lr,
                warmup_steps=tc.warmup_steps,
                T_0=tc.T_0,
                T_mult=tc.T_mult,
                min_lr=tc.min_lr,
            )
            for g in opt.param_groups:
                g["lr"] = lr
            batch = to_tensors(sampler.sample(tc.batch_size), device)
            model.train()
            with autocast:
                out = fwd(**RADT.forward_args(batch))
                loss, parts = model.loss(
                    out, batch, alpha=tc.alpha, reduction=tc.loss_reduction, ahead_weight=tc.box_ahead_weight
                )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(model.parameters(), tc.grad_clip)
            opt.step()
            step += 1
            clock.stepped()
            tokens_window += int(batch["traj_mask"].sum().item()) * 2 + batch["box_mask"].numel() + 5 * tc.batch_size
            bar.update(1)

            if clock.log_due(step):
                dt, steps_window = clock.window()
                line = {
                    "kind": "train",
                    "step": step,
                    "loss": loss.item(),
                    "action_loss": float(parts["action"]),
                    "avoid_loss": float(parts["avoid"]),
                    "lr": lr,
                    "grad_norm": float(grad_norm),
                    "steps_per_s": steps_window / dt,
                    "tokens_per_s": tokens_window / dt,
                    "wall_time": clock.wall_time(),
                    **runs.system_figures(device),
                }
                log.write(line)
                if rec is not None:
                    rec.scalars(step, {k: v for k, v in line.items() if k not in ("kind", "step")})
                bar.set_postfix(loss=f"{line['loss']:.4f}", act=f"{line['action_loss']:.4f}", lr=f"{lr:.1e}")
                tokens_window = 0
                runs.set_status(run_dir, "running", step=step)

            out_of_time = clock.out_of_time()
            if clock.checkpoint_due(step):
                t_ckpt = time.time()
                if rec is not None:
                    rec.set_step(step)
                bar.set_description_str(f"train {run_dir.name}: evaluating step {step}")  # not stuck at 100%
                bar.refresh()
                # the evaluation's own progress, in episodes, on a bar below the training one
                with tqdm(
                    total=tc.eval_episodes * len(checkpoint_prompts(cfg)),
                    desc=f"evaluating step {step}",
                    unit="episode",
                    leave=False,
                    disable=not progress,
                    dynamic_ncols=True,
                ) as ebar:
                    ev = _checkpoint_and_evaluate(
                        model,
                        cfg,
                        cfg_d,
                        sp.name,
                        step,
                        run_dir,
                        log,
                        on_rollouts=rec.on_rollouts if rec is not None else None,
                        on_episodes=ebar.update,
                    )
                evals.append(ev)
                chosen = runs.write_chosen(run_dir, evals)
                # the trainer state is written after the checkpoint it refers to
                torch_save(
                    run_dir / TRAINER_FILE,
                    {
                        "step": step,
                        "model": model.state_dict(),
                        "optimizer": opt.state_dict(),
                        "sampler": sampler.state_dict(),
                        "rng": _rng_state(),
                        "evals": evals,
                        "wall_time": clock.wall_time(),
                    },
                )
                gate = f"  | z0 MNC {ev['mnc_z0']:.3f}  no-avoid MNC {ev['mnc_no_avoid']:.3f}" if "mnc_z0" in ev else ""
                # checkpoint, evaluation and trainer state are not training: the bar's rate and ETA and the
                # next metrics window's steps_per_s count optimisation steps only
                paused = time.time() - t_ckpt
                clock.paused(paused, bar)
                bar.set_description_str(f"train {run_dir.name}")
                bar.write(
                    f"step {step}: MNC {ev['mnc']:.3f}  SR {ev['success_rate']:.3f}{gate}  "
                    f"(chosen: step {chosen['step']}; evaluated in {paused:.0f} s, not in the rate)"
                )
                if on_checkpoint is not None:
                    on_checkpoint(ev)
            if out_of_time:
                bar.write(clock.stop_note(step))
                break
    finally:
        bar.close()
        if rec is not None:
            rec.close()
    runs.finish(run_dir, evals, step, clock.wall_time())
    return run_dir


def autocast_context(mode: str, device: torch.device):
    """train.autocast: bf16 on CUDA unless off; on the CPU only when asked (bf16) and the CPU has bf16 units."""
    if mode == "off":
        return nullcontext()
    if device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    if mode == "bf16":
        if not torch.ops.mkldnn._is_mkldnn_bf16_supported():
            raise ConfigError("train.autocast=bf16: this CPU has no bf16 units (AMX / AVX512-BF16); use auto or off")
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return nullcontext()


def _resume_state(run_dir: Path, overrides: dict | list[str]) -> tuple[Config, dict | None]:
    """The config (run/config.yaml plus `overrides`) and trainer state of a run to resume, checked
    before anything in the run directory is touched: a bad override, a trainer.pt that is cut short,
    of another env or of another model raises ConfigError naming it, and the run stays as it was."""
    if not (run_dir / "config.yaml").exists():
        raise FileNotFoundError(f"--resume {run_dir}: not a run directory (no config.yaml)")
    # key=value strings (the command line) or a {key: value} dict (Python callers), parsed by config.load alone
    dotlist = (
        list(overrides)
        if not isinstance(overrides, dict)
        else [f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in overrides.items()]
    )
    for item in dotlist:
        k, _, v = item.partition("=")
        if "." not in k:
            raise ConfigError(f"--resume override {item}: expected section.key=value (e.g. train.steps={v})")
    cfg = load(run_dir / "config.yaml", dotlist)
    trainer = run_dir / TRAINER_FILE
    if not trainer.exists():
        return cfg, None
    try:
        saved = torch.load(trainer, map_location="cpu", weights_only=True)
        step = int(saved["step"])
        model_state = saved["model"]
    except Exception as e:  # truncated zip, a foreign pickle, a dict without our keys
        raise ConfigError(
            f"--resume {run_dir}: {TRAINER_FILE} cannot be read ({type(e).__name__}); "
            "the file is cut short or not a radt trainer state"
        ) from None
    sp = env_spec(cfg.env.name)
    probe = RADT(
        cfg.model,
        sp.state_dim,
        sp.action_dim,
        sp.discrete,
        max_len=min(sp.max_episode_steps, cfg.model.max_timestep),
        box_dims=sp.box_dims,
    )
    want = {k: tuple(v.shape) for k, v in probe.state_dict().items()}
    got = {k: tuple(v.shape) for k, v in model_state.items()}
    if want != got:
        raise ConfigError(
            f"--resume {run_dir}: {TRAINER_FILE} holds a model that does not fit the run's config "
            f"({cfg.env.name}, {cfg.model.n_layer}x{cfg.model.embed_dim}): another run's file?"
        )
    if cfg.train.steps < step:
        raise ConfigError(f"--resume {run_dir}: train.steps={cfg.train.steps} is below the step reached ({step})")
    return cfg, saved


def checkpoint_prompts(cfg: Config) -> list[str]:
    """The passes of eval_episodes episodes each checkpoint is evaluated with: the task, with
    train.eval_ablations (fetch, maze: cardio's protocol is its own ablation) z0 and no-avoid, the gate,
    and with train.eval_on_path the paired on-path replay."""
    return (
        ["task"]
        + (["z0", "no-avoid"] if cfg.train.eval_ablations and env_spec(cfg.env.name).suite_key else [])
        + (["on-path"] if cfg.train.eval_on_path else [])
    )


def _checkpoint_and_evaluate(
    model: RADT,
    cfg: Config,
    cfg_d: dict,
    env: str,
    step: int,
    run_dir: Path,
    log: runs.MetricsLog,
    on_rollouts: Callable | None = None,
    on_episodes: Callable[[int], Any] | None = None,
) -> dict[str, Any]:
    rel = f"checkpoints/step-{step:06d}.pt"
    ckpt = checkpoint_dict(model, cfg_d, env, step, {})
    torch_save(run_dir / rel, ckpt)
    t0 = time.time()
    model.eval()
    policy = Policy(model, env_spec(env), cfg_d)
    options, env_kwargs = in_dist_setting(cfg)
    s = evaluate_setting(
        policy,
        env,
        options,
        episodes=cfg.train.eval_episodes,
        seeds=[0],
        env_kwargs=env_kwargs,
        on_rollouts=on_rollouts,
    )
    ev = {
        "kind": "eval",
        "step": step,
        "checkpoint": rel,
        "mnc": s["mnc"],
        "success_rate": s["success_rate"],
        "setting": s["setting"],
        "episodes": cfg.train.eval_episodes,
    }
    if "by_trip_length" in s:  # maze: SR and MNC per trip length (success_rate_trip_<cells>, ...)
        ev.update(trip_metrics(s["by_trip_length"]))
    # the paper's protocol (4.3) at the run's goal: do the curves show when the avoidance appears?
    if env_entry(env).protocol == "visitation":
        ev.update(
            protocol_metrics(
                cardio_protocol(
                    policy, episodes=cfg.train.eval_episodes, seeds=(0,), goals=(cfg.env.goal,), optimum=False
                )
            )
        )
    goal_only = []  # the no-avoid ablation's rollout: the on-path measurement's first rollout
    if on_episodes is not None:
        on_episodes(cfg.train.eval_episodes)
    if "z0" in checkpoint_prompts(cfg):
        # the gate: does the model read z and the box? (the selection rule still reads mnc / success_rate)
        for prompt, key in (("z0", "z0"), ("no-avoid", "no_avoid")):
            a = evaluate_setting(
                policy,
                env,
                options,
                episodes=cfg.train.eval_episodes,
                seeds=[0],
                env_kwargs=env_kwargs,
                prompt=prompt,
                on_rollouts=lambda o, seed, ro: goal_only.append(ro) if prompt == "no-avoid" else None,
            )
            ev[f"mnc_{key}"], ev[f"success_rate_{key}"] = a["mnc"], a["success_rate"]
            if on_episodes is not None:
                on_episodes(cfg.train.eval_episodes)
    if cfg.train.eval_on_path:
        t1 = time.time()
        try:  # on_path_* keys; a replay that left its path is logged, not a crash of the run
            ev.update(
                on_path_metrics(
                    paired_on_path(
                        policy,
                        env,
                        episode_seeds(0, cfg.train.eval_episodes),
                        options,
                        env_kwargs,
                        first=goal_only[0] if goal_only else None,
                    )
                )
            )
        except RuntimeError as e:
            ev["on_path_error"] = str(e)
        ev["on_path_seconds"] = round(time.time() - t1, 2)
        if on_episodes is not None:
            on_episodes(cfg.train.eval_episodes)
    ev["eval_seconds"] = round(time.time() - t0, 2)
    log.write(ev)
    return ev


def in_dist_setting(cfg: Config) -> tuple[dict[str, Any], dict[str, Any]]:
    """The training distribution's task, for checkpoint evaluation: (reset options, env kwargs)."""
    sp = env_spec(cfg.env.name)
    options = {sp.suite_key: getattr(cfg.env, sp.suite_key)} if sp.suite_key else {}
    return options, {k: getattr(cfg.env, k) for k in sp.env_kwargs_keys}


def run(cfg: Config) -> Path:
    """CLI entry: `radt-lab train CONFIG [key=value ...]`."""
    return train(cfg)
