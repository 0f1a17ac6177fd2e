"""Sweeps: a search space over config keys, run by Ray Tune; each trial is an ordinary run folder.

    radt-lab sweep configs/sweeps/maze-cpu.yaml --num-samples 4 --max-concurrent 2
    spec = load_spec("configs/sweeps/maze-cpu.yaml")
    trials = expand(spec)                         # [{key: value}] per trial: no Ray needed
    sweep_dir = run_sweep(spec, num_cpus=2)       # recordings/maze-cpu/maze-cpu-t000/ ... + sweep.json

A sweep file names a base config, fixed overrides and a space (appendix B's random search):

    name: maze-cpu                 # the sweep folder under `root` (default: the file's stem)
    base: configs/maze-small.yaml  # the config every trial starts from (relative to the working folder)
    overrides: [train.max_minutes=5]
    num_samples: 4                 # random draws of the space; --num-samples overrides
    seed: 0                        # the draws' seed: the same file draws the same trials
    max_concurrent: 2
    resources: {cpu: 1, gpu: 0}    # per trial (a GPU fraction such as 0.25 shares a GPU)
    scheduler: {asha: {grace_period: 1, reduction_factor: 2}}   # optional early stopping
    space:
      model.n_head: {choice: [1, 2, 4]}
      model.embed_dim: {times: [64, model.n_head]}    # derived: 64 * n_head, as the paper fixes it
      model.adelta: {uniform: [0.0, 3.0]}
      train.lr: {loguniform: [1.0e-5, 1.0e-3]}
      train.warmup_steps: {randint: [100, 1000]}      # low inclusive, high exclusive
      train.scheduler: {grid: [lambdalr, cosine_warm_restarts]}   # every value, for every draw
      train.seed: [0, 1, 2]                           # a plain list is a grid: seed repeats
      train.T_0: 1000                                 # a plain value is fixed

The trials are drawn here, before Ray starts (num_samples draws x the grid's product, in that order),
and handed to Tune as one grid, so seed repeats of a draw share its values and a rerun draws the
same trials. Trial i is the run folder `<root>/<name>/<name>-tNNN`, trained by `radt.train.train`
in a Tune worker; its checkpoint evaluations are reported to Tune as they come (MNC, SR, and the
trial's chosen checkpoint so far). Tune's scalar `objective` (for ASHA) is the chosen checkpoint's
SR minus its MNC; the ranking that `radt-lab sweep` prints at the end and `radt-lab runs compare
SWEEP` gives is the selection rule itself (radt.runs.rank_sweep).

With an address, trials run on that Ray cluster's nodes: each needs radt-lab installed, the dataset at
data.path, and the sweep folder on a filesystem they share (trials write their run folders there).

Before Ray starts, every trial's config and inputs are checked as `radt-lab train` checks them
(`check_trials`): a missing dataset is one error line in seconds, not a failed trial each. While it
runs, the driver prints each failed trial's error by its name; when every trial failed, the sweep ends
in one error (rc 2). Ctrl-C or SIGTERM ends it cleanly: Ray is shut down and the trials it cut off are
marked `interrupted`.

A sweep survives its driver: a rerun of the same command resumes it from what this project wrote,
sweep.json and the trials' run folders. A trial that was cut off resumes its own run folder from its
last checkpoint (`train(resume=...)`), and one that had finished (or that the scheduler stopped,
marked `stopped`) reports its result again instead of training, so nothing is trained twice. Tune's
own state in `<sweep>/.tune` is set aside unread (to .tune-previous), never restored: restoring
unpickles it, and a pickle from a folder can run any code.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import json
import math
import os
import re
import shutil
import signal
import sys
import threading
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from radt import runs
from radt.config import Config, ConfigError, flatten, load, to_dict
from radt.io import write_json

SPACE_KINDS = ("choice", "uniform", "loguniform", "randint", "grid", "times")
SWEEP_FILE = "sweep.json"
TUNE_DIR = ".tune"


class SweepError(ValueError):
    """A sweep file, or a request to run one, that does not fit: names the key, the value, and what was expected."""


@dataclass
class SweepSpec:
    name: str
    base: str | None = None
    overrides: list[str] = field(default_factory=list)
    space: dict[str, Any] = field(default_factory=dict)
    num_samples: int = 1
    seed: int = 0
    max_concurrent: int = 0  # 0: as many as the resources allow
    root: str = "recordings"
    cpu: float = 1.0
    gpu: float = 0.0
    scheduler: dict[str, Any] | None = None
    file: str = ""


# -- the sweep file ------------------------------------------------------------------------------


def _schema_keys() -> set[str]:
    return set(flatten(to_dict(Config())))


def _check_space(space: dict[str, Any], where: str) -> None:
    import difflib

    known = _schema_keys()
    for key, v in space.items():
        if key not in known:
            near = difflib.get_close_matches(key, sorted(known), n=3)
            raise SweepError(
                f"{where}: space key {key!r} is not a config key"
                + (f" (did you mean {', '.join(near)}?)" if near else "; expected section.key, e.g. model.n_layer")
            )
        if not isinstance(v, dict):
            if isinstance(v, list) and not v:
                raise SweepError(f"{where}: space {key}: an empty list; expected values to grid over")
            continue  # a list is a grid, anything else a fixed value
        if len(v) != 1 or next(iter(v)) not in SPACE_KINDS:
            raise SweepError(
                f"{where}: space {key}: {v!r}; expected one of {', '.join(SPACE_KINDS)} as the only key, "
                "e.g. {choice: [1, 2]}, or a list (a grid), or a fixed value"
            )
        kind, arg = next(iter(v.items()))
        if kind in ("choice", "grid"):
            if not isinstance(arg, list) or not arg:
                raise SweepError(f"{where}: space {key}: {kind} {arg!r}; expected a non-empty list of values")
        elif kind in ("uniform", "loguniform", "randint"):
            ok = (
                isinstance(arg, list)
                and len(arg) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in arg)
                and arg[0] < arg[1]
            )
            if ok and kind == "loguniform":
                ok = arg[0] > 0
            if ok and kind == "randint":
                ok = all(isinstance(x, int) for x in arg)
            if not ok:
                need = {
                    "uniform": "[low, high] numbers, low < high",
                    "loguniform": "[low, high], 0 < low < high",
                    "randint": "[low, high) integers, low < high",
                }[kind]
                raise SweepError(f"{where}: space {key}: {kind} {arg!r}; expected {need}")
        elif kind == "times":
            ok = (
                isinstance(arg, list)
                and len(arg) == 2
                and isinstance(arg[0], (int, float))
                and not isinstance(arg[0], bool)
                and isinstance(arg[1], str)
            )
            if not ok:
                raise SweepError(
                    f"{where}: space {key}: times {arg!r}; expected [factor, other.key], e.g. [64, model.n_head]"
                )
            other = space.get(arg[1])
            if arg[1] not in space or (isinstance(other, dict) and "times" in other):
                raise SweepError(
                    f"{where}: space {key}: times names {arg[1]!r}; expected another key of the space "
                    "that is drawn, gridded or fixed (not itself derived)"
                )


def load_spec(path: str | Path) -> SweepSpec:
    """Read and check a sweep file; a relative `base` is taken from the working folder."""
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    from radt.config import read_yaml

    p = Path(path)
    if not p.is_file():
        raise SweepError(f"sweep file {str(p)!r} does not exist; the shipped ones are in configs/sweeps/")
    try:  # radt.config.read_yaml: a folder, a non-UTF-8 file or text that is not YAML (README.md) in one line
        raw = OmegaConf.to_container(read_yaml(p, "sweep file"))
    except (OmegaConfBaseException, ValueError) as e:
        raise SweepError(f"{p}: not a readable YAML sweep file ({str(e).splitlines()[0]})") from None
    if not isinstance(raw, dict):
        raise SweepError(f"{p}: expected a mapping with base, space, ... at the top")
    known = {
        "name",
        "base",
        "overrides",
        "space",
        "num_samples",
        "seed",
        "max_concurrent",
        "root",
        "resources",
        "scheduler",
    }
    extra = sorted(set(raw) - known)
    if extra:
        raise SweepError(f"{p}: unknown key(s) {', '.join(extra)}; expected {', '.join(sorted(known))}")
    res = raw.get("resources") or {}
    if not isinstance(res, dict) or set(res) - {"cpu", "gpu"}:
        raise SweepError(f"{p}: resources {res!r}; expected {{cpu: N, gpu: F}}")
    spec = SweepSpec(
        name=str(raw.get("name") or p.stem),
        base=raw.get("base"),
        overrides=list(raw.get("overrides") or []),
        space=dict(raw.get("space") or {}),
        num_samples=raw.get("num_samples", 1),
        seed=raw.get("seed", 0),
        max_concurrent=raw.get("max_concurrent", 0),
        root=str(raw.get("root", "recordings")),
        cpu=res.get("cpu", 1),
        gpu=res.get("gpu", 0),
        scheduler=raw.get("scheduler"),
        file=str(p),
    )
    check_spec(spec)
    return spec


def check_spec(spec: SweepSpec) -> None:
    where = spec.file or f"sweep {spec.name}"
    if not spec.name or "/" in spec.name or spec.name.startswith("."):
        raise SweepError(f"{where}: name {spec.name!r}; expected a folder name (no '/', not starting with '.')")
    for key in ("num_samples", "max_concurrent", "seed"):
        v = getattr(spec, key)
        low = 1 if key == "num_samples" else 0
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise SweepError(f"{where}: {key} {v!r}; expected an integer >= {low}")
    for key in ("cpu", "gpu"):
        v = getattr(spec, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or v < 0 or (key == "cpu" and v <= 0):
            raise SweepError(f"{where}: resources.{key} {v!r}; expected a number {'> 0' if key == 'cpu' else '>= 0'}")
    if spec.base is not None and not Path(spec.base).is_file():
        raise SweepError(
            f"{where}: base {spec.base!r} does not exist (relative to the working folder "
            f"{os.getcwd()}); expected a config file such as configs/maze-small.yaml"
        )
    if spec.scheduler is not None:
        s = spec.scheduler
        if not (
            isinstance(s, dict)
            and set(s) == {"asha"}
            and isinstance(s["asha"] or {}, dict)
            and set(s["asha"] or {}) <= {"grace_period", "reduction_factor"}
        ):
            raise SweepError(
                f"{where}: scheduler {s!r}; expected {{asha: {{grace_period: N, reduction_factor: N}}}} or none"
            )
    _check_space(spec.space, where)
    for o in spec.overrides:
        if not isinstance(o, str) or "=" not in o:
            raise SweepError(f"{where}: override {o!r}; expected key=value, e.g. train.steps=2000")


# -- drawing the trials ----------------------------------------------------------------------------


def _plain(v):
    """numpy scalars as Python numbers (they go into YAML, JSON and Tune's config)."""
    return v.item() if hasattr(v, "item") else v


def expand(spec: SweepSpec, num_samples: int | None = None) -> list[dict[str, Any]]:
    """Every trial's values, {key: value}: num_samples random draws, each crossed with the grid."""
    import numpy as np

    n = spec.num_samples if num_samples is None else num_samples
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SweepError(f"--num-samples {n!r}: expected an integer >= 1")
    rng = np.random.default_rng(spec.seed)
    grid_keys = [k for k, v in spec.space.items() if isinstance(v, list) or (isinstance(v, dict) and "grid" in v)]
    grid_values = [v if isinstance(v, list) else v["grid"] for k, v in spec.space.items() if k in grid_keys]
    trials = []
    for _ in range(n):
        drawn: dict[str, Any] = {}
        for key, v in spec.space.items():  # in file order, so a file's draws never depend on dict order
            if key in grid_keys:
                continue
            if not isinstance(v, dict):
                drawn[key] = v
                continue
            kind, arg = next(iter(v.items()))
            if kind == "choice":
                drawn[key] = _plain(arg[int(rng.integers(len(arg)))])
            elif kind == "uniform":
                drawn[key] = float(rng.uniform(arg[0], arg[1]))
            elif kind == "loguniform":
                drawn[key] = float(math.exp(rng.uniform(math.log(arg[0]), math.log(arg[1]))))
            elif kind == "randint":
                drawn[key] = int(rng.integers(arg[0], arg[1]))
        for combo in itertools.product(*grid_values):
            values = dict(drawn)
            values.update(zip(grid_keys, combo))
            for key, v in spec.space.items():
                if isinstance(v, dict) and "times" in v:
                    factor, other = v["times"]
                    x = factor * values[other]
                    values[key] = int(x) if float(x).is_integer() and isinstance(factor, int) else x
            trials.append({k: values[k] for k in spec.space})
    return trials


def _override(key: str, v: Any) -> str:
    return f"{key}={v if isinstance(v, str) else json.dumps(v)}"


def trial_name(spec: SweepSpec, index: int) -> str:
    return f"{spec.name}-t{index:03d}"


def _tune_trial_name(name: str, trial) -> str:
    """Tune's name for a trial is its run folder's (Tune's own files go under <sweep>/.tune/<name>)."""
    return f"{name}-t{int(trial.config['trial']['index']):03d}"


def sweep_dir(spec: SweepSpec) -> Path:
    return Path(spec.root).resolve() / spec.name


def trial_config(spec: SweepSpec, index: int, values: dict[str, Any]) -> Config:
    """The trial's full config: base <- fixed overrides <- its values; its run folder in the sweep's,
    data.path absolute (a Tune worker may start elsewhere), one torch thread per CPU it holds."""
    try:
        cfg = load(spec.base, list(spec.overrides) + [_override(k, v) for k, v in values.items()])
    except ConfigError as e:
        raise SweepError(
            f"{spec.file or spec.name}: trial {index} ({', '.join(_override(k, v) for k, v in values.items())}): {e}"
        ) from None
    cfg.run.root = str(sweep_dir(spec))
    cfg.run.name = trial_name(spec, index)
    cfg.run.preset = cfg.run.preset or (Path(spec.base).stem if spec.base else "")
    cfg.data.path = str(Path(cfg.data.path).resolve())
    if cfg.train.threads == 0:
        cfg.train.threads = max(1, int(spec.cpu))
    return cfg


def check_trials(spec: SweepSpec, trials: list[dict[str, Any]]) -> list[Config]:
    """Every trial's config and inputs checked as `radt-lab train` checks them (radt.train.check_inputs:
    the dataset there and of the env, init_from's weights fitting), before Ray starts, so a mistake
    common to the trials is one error line in seconds rather than a failed trial each."""
    from radt.train import check_inputs

    configs = [trial_config(spec, i, values) for i, values in enumerate(trials)]
    by_inputs: dict[tuple, list[int]] = {}  # trials with the same inputs are checked once
    for i, cfg in enumerate(configs):
        # the model config matters only to init_from's weights
        model = json.dumps(to_dict(cfg)["model"], sort_keys=True) if cfg.train.init_from else ""
        key = (cfg.data.path, cfg.env.name, cfg.train.init_from, model)
        by_inputs.setdefault(key, []).append(i)
    for members in by_inputs.values():
        try:
            check_inputs(configs[members[0]])
        except (FileNotFoundError, ConfigError, ValueError) as e:
            who = (
                f"trial {trial_name(spec, members[0])}"
                if len(members) == 1
                else f"{'every trial' if len(members) == len(trials) else f'{len(members)} trials'} "
                f"({trial_name(spec, members[0])}, ...)"
            )
            raise SweepError(f"{spec.file or spec.name}: {who}: {e}") from None
    return configs


# -- one trial, inside a Tune worker ---------------------------------------------------------------


def _metrics(ev: dict[str, Any], chosen: dict[str, Any], run_dir: Path) -> dict[str, Any]:
    return {
        "step": ev["step"],
        "mnc": ev["mnc"],
        "success_rate": ev["success_rate"],
        "chosen_step": chosen["step"],
        "chosen_mnc": chosen["mnc"],
        "chosen_success_rate": chosen["success_rate"],
        "objective": chosen["success_rate"] - chosen["mnc"],
        "run": str(run_dir),
    }


def _mark_trial(run_dir: Path, spec: SweepSpec, index: int) -> None:
    """run.json names the sweep and the trial's index, so a trial copied out of its folder still says so."""
    rd = runs.RunDir(run_dir)
    info = runs.read_json(rd.info)
    if info is not None and info.get("sweep") != spec.name:
        write_json(rd.info, dict(info, sweep=spec.name, trial=index))


def run_trial(config: dict[str, Any], spec: dict[str, Any]) -> None:
    """Tune's function trainable: train (or resume, or only report) trial config["index"]."""
    from ray import tune

    from radt.train import train

    spec_ = SweepSpec(**spec)
    index, values = int(config["trial"]["index"]), config["trial"]["values"]
    run_dir = sweep_dir(spec_) / trial_name(spec_, index)
    evals: dict[int, dict] = {}
    reported = []

    def on_checkpoint(ev: dict[str, Any]) -> None:
        if not reported:
            _mark_trial(run_dir, spec_, index)
        evals[ev["step"]] = ev
        chosen = runs.select_checkpoint(list(evals.values()))
        reported.append(ev["step"])
        tune.report(_metrics(ev, chosen, run_dir))

    rd = runs.RunDir(run_dir)
    status = rd.read_status()
    try:
        if rd.info.exists():
            for rec in rd.read_metrics("eval"):
                evals[rec["step"]] = rec
            # finished, or stopped by the scheduler in an earlier driver: its result stands, reported again
            if status.get("state") not in ("finished", "stopped"):
                train(resume=run_dir, progress=False, on_checkpoint=on_checkpoint)
        else:
            train(trial_config(spec_, index, values), progress=False, on_checkpoint=on_checkpoint)
    except SystemExit:  # Tune's way of ending a trial its scheduler stopped, at a report
        runs.set_status(run_dir, "stopped", error="stopped early by the sweep's scheduler")
        raise
    _mark_trial(run_dir, spec_, index)
    if not reported and evals:  # finished before this call: its result, once, for Tune's table
        chosen = runs.select_checkpoint(list(evals.values()))
        tune.report(_metrics(evals[max(evals)], chosen, run_dir))


# -- the driver --------------------------------------------------------------------------------------


def _trial_error_line(trial) -> str:
    """The exception line of a failed trial's error.txt (Tune's copy of its traceback)."""
    path = getattr(trial, "error_file", None)
    try:
        lines = [ln.strip() for ln in Path(path).read_text(errors="replace").splitlines() if ln.strip()] if path else []
    except OSError:
        lines = []
    for ln in reversed(lines):
        if re.match(r"^[\w.]+(Error|Exception|Exit|Interrupt)\b", ln):
            return ln
    return lines[-1] if lines else "(no error.txt)"


def _error_callback(name: str):
    """A Tune callback that prints each failed trial's error on the driver, by its run folder's name,
    and keeps them, so a sweep whose every trial failed ends in one error."""
    from ray.tune import Callback

    class TrialErrors(Callback):
        def __init__(self):
            self.errors: dict[str, str] = {}

        def on_trial_error(self, iteration, trials, trial, **info):
            self.errors[str(trial)] = line = _trial_error_line(trial)
            print(f"sweep {name}: trial {trial} failed: {line}", file=sys.stderr, flush=True)

        def on_step_begin(self, iteration, trials, **info):
            # a Ctrl-C or SIGTERM that landed while Ray's C++ wait checked the signals became an
            # "interrupted" status there and no KeyboardInterrupt here: the latch keeps it (_interrupt)
            if _was_signalled():  # by reference: Tune pickles its callbacks, and an Event holds a lock
                raise KeyboardInterrupt("signal received during a Ray call")

    return TrialErrors()


def set_aside_tune_state(folder: Path) -> Path | None:
    """Move an earlier driver's Tune state (<sweep>/.tune) to .tune-previous, unread. Restoring it would
    unpickle tuner.pkl and the trial states in experiment_state-*.json, and a pickle runs whatever code
    it names, so a folder someone handed over could run code here. A sweep resumes from what this
    project wrote and reads as data instead: sweep.json and the trials' run folders (JSON, metrics,
    weights-only checkpoints), where finished and stopped trials report their result again and cut-off
    ones resume from their last checkpoint."""
    tune_dir = folder / TUNE_DIR
    if not tune_dir.exists() and not tune_dir.is_symlink():
        return None
    previous = folder / f"{TUNE_DIR}-previous"
    if previous.is_symlink() or previous.is_file():
        previous.unlink()
    elif previous.exists():
        shutil.rmtree(previous)
    tune_dir.rename(previous)
    return previous


def _mark_left_running(folder: Path, state: str, why: str) -> list[Path]:
    """Trials whose status still says running once Tune is done with them: stopped by the scheduler
    (their worker killed before it could say so) or cut off by the driver's end."""
    marked = []
    for run in runs.sweep_trials(folder):
        if runs.RunDir(run).read_status().get("state") == "running":
            runs.set_status(run, state, error=why)
            marked.append(run)
    return marked


def _write_sweep_file(spec: SweepSpec, trials: list[dict[str, Any]]) -> Path:
    folder = sweep_dir(spec)
    old = runs.read_json(folder / SWEEP_FILE)
    if old is not None and old.get("trials") != trials:
        raise SweepError(
            f"{folder} holds sweep {spec.name!r} with {len(old.get('trials', []))} other trials "
            f"(another space, seed or --num-samples); expected the same ones to resume it, or give the "
            "sweep another name (name: in the file) or root"
        )
    doc = {
        "name": spec.name,
        "file": spec.file,
        "spec": dataclasses.asdict(spec),
        "trials": trials,
        "created": (old or {}).get("created") or datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    return write_json(folder / SWEEP_FILE, doc)


def run_sweep(
    spec: SweepSpec,
    num_samples: int | None = None,
    address: str | None = None,
    max_concurrent: int | None = None,
    num_cpus: int | None = None,
    verbose: int = 1,
) -> Path:
    """Run (or resume) the sweep on Ray Tune; returns the sweep folder. address=None starts a local
    Ray with `num_cpus` (default: the machine's cores); an address joins that cluster."""
    trials = expand(spec, num_samples)
    # the options first (instant), then every trial's config and data (as `radt-lab train` checks them)
    k = spec.max_concurrent if max_concurrent is None else max_concurrent
    if isinstance(k, bool) or not isinstance(k, int) or k < 0:
        raise SweepError(f"--max-concurrent {k!r}: expected an integer >= 0 (0: as many as the resources allow)")
    check_trials(spec, trials)
    try:
        import ray
        from ray import tune
    except ImportError:
        raise SweepError("radt-lab sweep needs Ray Tune, an optional extra: pip install -e '.[sweep]'") from None
    folder = sweep_dir(spec)
    _write_sweep_file(spec, trials)
    os.environ.setdefault("RAY_CHDIR_TO_TRIAL_DIR", "0")  # paths in configs stay relative to where the user is
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "1")
    # Ctrl-C is a KeyboardInterrupt out of fit(), as everywhere else in radt-lab: Tune's own handler
    # would return from fit() as if the sweep had ended, and its trials would look stopped, not cut off
    os.environ.setdefault("TUNE_DISABLE_SIGINT_HANDLER", "1")
    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, log_to_driver=True)
        else:
            ray.init(
                num_cpus=num_cpus or os.cpu_count(), include_dashboard=False, object_store_memory=200 * 1024 * 1024
            )
    trainable = tune.with_resources(
        tune.with_parameters(run_trial, spec=dataclasses.asdict(spec)), {"cpu": spec.cpu, "gpu": spec.gpu}
    )
    set_aside_tune_state(folder)  # never restored: see there
    errors = _error_callback(spec.name)
    # SIGTERM ends the sweep as Ctrl-C does (Ray's own handler would exit without marking the trials), and
    # both are latched: a KeyboardInterrupt raised while Ray's C++ code polls the signals is swallowed there
    _SIGNALLED.clear()
    main = threading.current_thread() is threading.main_thread()
    old_term = signal.signal(signal.SIGTERM, _interrupt) if main else None
    old_int = signal.signal(signal.SIGINT, _interrupt) if main else None
    interrupted = True
    try:
        scheduler, extra = None, {}
        if spec.scheduler:
            from ray.tune.schedulers import ASHAScheduler

            base = trial_config(spec, 0, trials[0])
            asha = dict(spec.scheduler["asha"] or {})
            scheduler = ASHAScheduler(
                max_t=math.ceil(base.train.steps / base.train.ckpt_every),
                grace_period=asha.get("grace_period", 1),
                reduction_factor=asha.get("reduction_factor", 2),
            )
            extra = {"metric": "objective", "mode": "max"}
        tuner = tune.Tuner(
            trainable,
            param_space={"trial": tune.grid_search([{"index": i, "values": v} for i, v in enumerate(trials)])},
            tune_config=tune.TuneConfig(
                num_samples=1,
                max_concurrent_trials=k or None,
                scheduler=scheduler,
                trial_name_creator=functools.partial(_tune_trial_name, spec.name),
                trial_dirname_creator=functools.partial(_tune_trial_name, spec.name),
                **extra,
            ),
            run_config=tune.RunConfig(
                name=TUNE_DIR,
                storage_path=str(folder),
                verbose=verbose,
                callbacks=[errors],
                failure_config=tune.FailureConfig(max_failures=0),
            ),
        )
        tuner.fit()
        interrupted = False
    finally:
        if started:
            ray.shutdown()  # the trial workers end here, so what still says running did not finish
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        if old_int is not None:
            signal.signal(signal.SIGINT, old_int)
        if interrupted:
            _mark_left_running(folder, "interrupted", "the sweep's driver ended before this trial did")
        else:
            _mark_left_running(folder, "stopped", "stopped early by the sweep's scheduler")
    if errors.errors and len(errors.errors) == len(trials):
        first, line = next(iter(errors.errors.items()))
        raise SweepError(
            f"sweep {spec.name}: every trial failed ({len(trials)}); the first, {first}: {line} "
            f"(each trial's traceback is in {folder / TUNE_DIR}/<trial>/error.txt)"
        )
    return folder


_SIGNALLED = threading.Event()  # a Ctrl-C or SIGTERM reached the driver during this sweep


def _interrupt(signum, frame):
    _SIGNALLED.set()
    raise KeyboardInterrupt(f"signal {signum}")


def _was_signalled() -> bool:
    return _SIGNALLED.is_set()
