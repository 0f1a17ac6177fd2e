"""The pipeline's command line: a subcommand per stage, each with its file work and printing (the
core below it, radt.train, radt.evaluate and the rest, returns values and never prints a table).
The lab (lab/cli.py, the `radt-lab` entry point) adds its own two, `serve` and `replay`.

    radt-lab collect fetch --steps 2000000 --out data/fetch
    radt-lab dataset info data/fetch
    radt-lab dataset relabel-stats data/fetch --sampler contour
    radt-lab train configs/fetch-small.yaml train.steps=4000
    radt-lab eval recordings/<run> --suite default
    radt-lab eval recordings/<run> --suite in_dist --prompt no-avoid   # does the model read the box?
    radt-lab runs --where "env=maze and model.n_layer=2" --sort best.mnc
    radt-lab runs compare SWEEP                                 # a sweep's trials ranked, the best config as YAML
    radt-lab sweep configs/sweeps/maze-cpu.yaml --num-samples 4 # Ray Tune (the sweep extra); rerun to resume
    radt-lab baseline train wgcsl --env maze train.steps=2000   # the paper's baselines (radt/baselines)
    radt-lab baseline eval recordings/<run> --seeds 0 1 2
    radt-lab table maze-counts --plot maze.png                  # the paper's Table 2: ours beside the paper's

Each subcommand is a thin wrapper over a function in radt/ that the tests call directly.
Expected failures (bad arguments, missing files) print one `error:` line and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _collect(a):
    from radt.data.collect import collect
    from radt.data.dataset import format_info

    ds = collect(
        a.env,
        steps=a.steps,
        out=a.out,
        seed=a.seed,
        workers=a.workers,
        overwrite=a.overwrite,
        impassable=a.impassable,
        episode_steps=a.episode_steps,
    )
    print(format_info(ds.info()))


def _dataset_info(a):
    from radt.data.dataset import Dataset, format_info

    ds = Dataset.load(a.path)
    info = ds.info()
    if a.reach and not ds.spec.discrete:
        from radt.data.coverage import task_reach

        info["task_reach"] = task_reach(ds, ds.spec)
    print(json.dumps(info, indent=2) if a.json else format_info(info))
    if a.reach and "task_reach" in info and not a.json:
        r = info["task_reach"]
        by = ", ".join(f"{k}: {v:.1%}" for k, v in r["reach_share_by_distance"].items())
        print(
            f"task reach   of walks starting within {r['start_radius']:g} of an evaluated start, "
            f"{r['reach_share_mean']:.1%} come within {r['goal_radius']:g} of its goal "
            f"(by start-goal distance {by}; median first step {r['median_first_step']:.0f})"
        )
    if a.map:
        from radt.data.coverage import plot_visitation

        plot_visitation(ds, ds.spec, a.map)
        print(f"wrote {a.map}")


def _relabel_cfg(a, ds):
    """The relabel settings: --config's (else the defaults, for the dataset's own env), --sampler on top."""
    from radt.config import ConfigError, load
    from radt.envs import entry as env_entry

    cfg = load(a.config, list(a.overrides or []))
    env = ds.spec.name
    if a.config and cfg.env.name != env:
        raise ConfigError(f"--config {a.config} is for env {cfg.env.name!r}, but {a.path} holds {env!r} data")
    cfg.env.name = env
    explicit = a.config or any(o.startswith("relabel.sampler=") for o in (a.overrides or []))
    # the paper's sampler for the env (appendix C, its registry entry) when neither --sampler nor --config says
    cfg.relabel.sampler = a.sampler or (cfg.relabel.sampler if explicit else env_entry(env).paper_sampler)
    return cfg


def _dataset_relabel_stats(a):
    from radt.data.dataset import Dataset
    from radt.data.relabel import format_relabel_stats, relabel_stats

    ds = Dataset.load(a.path)
    cfg = _relabel_cfg(a, ds)
    if not a.coverage:
        print(format_relabel_stats(relabel_stats(ds, ds.spec, cfg.relabel)))
        return
    from radt.data.coverage import coverage_json, format_coverage, plot_coverage, prompt_coverage

    # cardio's prompts are drawn in the trainer's batches (per_batch relabels every batch)
    cov = prompt_coverage(ds, ds.spec, cfg.relabel, batch_size=cfg.train.batch_size, batches=a.batches)
    print(json.dumps(coverage_json(cov), indent=2) if a.json else format_coverage(cov))
    if a.plot:
        plot_coverage(cov, a.plot)
        print(f"wrote {a.plot}")


def _dataset_relabel_samples(a):
    from radt.data.dataset import Dataset
    from radt.data.relabel import relabel_examples
    from radt.record.hulls import record_relabel_samples

    ds = Dataset.load(a.path)
    cfg = _relabel_cfg(a, ds)
    examples = relabel_examples(ds, ds.spec, cfg.relabel, n=a.n)
    paths = record_relabel_samples(examples, ds.spec, cfg.relabel, a.out, meta=ds.meta)
    print("wrote " + ", ".join(str(p) for p in paths))


def _dataset_stitch(a):
    from radt.data.dataset import Dataset, DatasetError, format_info
    from radt.stitch import stitch, with_source
    from radt.plan import PlanConfig

    src = Dataset.load(a.path)
    if Path(a.out).exists() and not a.overwrite:  # before the minutes of stitching, not after
        raise DatasetError(f"{a.out}: already exists (pass --overwrite or choose another --out)")
    episodes = len(src) if a.episodes is None else a.episodes
    plan = PlanConfig(n_nodes=a.nodes)
    ds = stitch(src, episodes, hops=a.hops, top=a.top, n_goals=a.goals, seed=a.seed, plan=plan, order=a.order)
    st = ds.meta["stitch"]
    if not a.alone:
        ds = with_source(ds, src)
    ds.meta["path"] = a.out
    ds.save(a.out, overwrite=a.overwrite)
    print(
        f"stitched {st['kept']} walks ({st['reached_goal']:.0%} reached their goal)"
        + ("" if a.alone else f" after the {len(src)} source episodes")
        + f" -> {a.out}"
    )
    print(format_info(ds.info()))


def _dataset_export_minari(a):
    from radt.data.dataset import Dataset, export_minari

    print(export_minari(Dataset.load(a.path), a.dataset_id))


def _train(a):
    from radt.config import load
    from radt.train import train

    if a.resume:
        extra = list(a.overrides or [])
        if a.config and "=" in a.config:  # `train --resume RUN train.steps=N`: no config file given
            extra.insert(0, a.config)
        run = train(resume=a.resume, overrides_on_resume=extra)  # parsed by radt.config.load, as for a new run
    else:
        if not a.config:
            raise SystemExit(
                "error: radt-lab train needs a CONFIG file (e.g. configs/fetch-small.yaml) or --resume RUN"
            )
        cfg = load(a.config, list(a.overrides or []))
        if not cfg.run.preset:
            cfg.run.preset = Path(a.config).stem
        run = train(cfg)
    print(f"run directory: {run}")


def _eval(a):
    from radt.baselines.common import is_baseline_checkpoint
    from radt.cli.evaluate import run

    if is_baseline_checkpoint(a.target):  # a baseline run: evaluated on the one setting it was trained for
        if (
            a.prompt != "task"
            or a.record
            or a.plan != "none"
            or a.starts != "paper"
            or a.z_guidance is not None
            or a.action_gain is not None
        ):
            raise ValueError(
                f"{a.target}: a baseline has no prompt to ablate, plan or decode otherwise, no recording "
                "and no cardio protocol; drop --prompt/--record/--plan/--starts/--z-guidance/--action-gain"
            )
        if a.suite != "in_dist":
            print("note: a baseline is retrained per setting; evaluating the one it was trained for", file=sys.stderr)
        from radt.baselines.common import evaluate_run

        evaluate_run(a.target, episodes=a.episodes, seeds=a.seeds, out=a.out)
        return
    run(
        a.target,
        suite=a.suite,
        episodes=a.episodes,
        seeds=a.seeds,
        record=a.record,
        out=a.out,
        prompt=a.prompt,
        plan=a.plan,
        plan_data=a.plan_data,
        starts=a.starts,
        z_guidance=a.z_guidance,
        action_gain=a.action_gain,
    )


def _repair(a):
    from radt.record.repair import repair

    print(f"wrote {repair(a.file, a.out)}")


BASELINE_CONFIGS = Path("configs/baselines")


def _baseline_train(a):
    import importlib

    from radt.baselines import ALGOS, envs as baseline_envs
    from radt.envs import DEFAULT_BASELINE_ENV

    if a.algo not in ALGOS:
        raise ValueError(f"baseline {a.algo!r}: expected one of {', '.join(ALGOS)}")
    config = Path(a.config) if a.config else BASELINE_CONFIGS / f"{a.algo}-{a.env or DEFAULT_BASELINE_ENV}.yaml"
    if not config.exists():
        raise FileNotFoundError(
            f"{config}: no such config; the presets are {BASELINE_CONFIGS}/{a.algo}-ENV.yaml "
            f"(ENV {' or '.join(baseline_envs())}), or pass --config FILE"
        )
    overrides = list(a.overrides or [])
    if a.env and a.config:  # the preset names its env; a config file given with --env is pointed at it
        overrides.insert(0, f"env.name={a.env}")
    run = importlib.import_module(f"radt.baselines.{a.algo}").run(config, overrides)
    print(f"run directory: {run}")


def _baseline_eval(a):
    from radt.baselines.common import evaluate_run

    evaluate_run(a.target, episodes=a.episodes, seeds=a.seeds, out=a.out)


def _table(a):
    from radt import tables

    t = tables.build(a.kind, runs_root=a.runs, radt=a.radt)  # a bad kind fails here, before any file is written
    text = tables.markdown(t)
    print(text, end="")
    # the "wrote" lines go to stderr, so that `radt-lab table KIND > FILE.md` holds the table alone
    if a.out:
        from radt.io import atomic_write

        atomic_write(Path(a.out), lambda f: f.write(text), mode="w")  # never a half-written table
        print(f"wrote {a.out}", file=sys.stderr)
    if a.json:
        from radt.io import write_json

        write_json(a.json, t)
        print(f"wrote {a.json}", file=sys.stderr)
    if a.plot:
        print(f"wrote {tables.plot(t, a.plot)}", file=sys.stderr)


def _runs(a):
    from radt.cli import runs as runs_cli

    runs_cli.main(a)


def _sweep(a):
    from radt import runs
    from radt.cli import runs as runs_cli
    from radt.sweep import load_spec, run_sweep

    spec = load_spec(a.file)
    try:
        folder = run_sweep(
            spec, num_samples=a.num_samples, address=a.address, max_concurrent=a.max_concurrent, num_cpus=a.num_cpus
        )
    except KeyboardInterrupt:
        print(
            f"sweep {spec.name} interrupted; its unfinished trials are marked so. Rerun "
            f"`radt-lab sweep {a.file}` (same options) to resume it",
            file=sys.stderr,
        )
        raise
    rank = runs.rank_sweep(folder)
    best = None
    if rank["best"]:
        from omegaconf import OmegaConf

        best = OmegaConf.to_yaml(OmegaConf.create(rank["best"]["config"]))
    print(runs_cli.sweep_text(rank, best))
    print(f"sweep folder: {folder}  (radt-lab runs {folder.parent} lists its trials; rerun this command to resume)")


class DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's "(default: X)" after each option's help, unless the help gives its default in words."""

    def _get_help_string(self, action):
        return action.help if "(default" in (action.help or "") else super()._get_help_string(action)


def build_parser(prog: str = "radt-lab", description: str = "RADT: the Reach-Avoid Decision Transformer.") -> tuple:
    """The pipeline's parser and its subcommands action, for a face (lab/cli.py) to add its own to."""
    p = argparse.ArgumentParser(prog=prog, description=description)
    sub = p.add_subparsers(dest="cmd", required=True)
    add_commands(sub)
    return p, sub


def add_commands(sub) -> None:
    """collect, dataset, train, eval, baseline, table, repair, runs, sweep: one subparser each."""
    from radt.baselines import envs as baseline_envs
    from radt.config import PROMPT_SAMPLERS
    from radt.envs import DEFAULT_BASELINE_ENV, SUITES, names
    from radt.evaluate import CARDIO_START_SETS, PLANS, PROMPTS
    from radt.stitch import STITCH_ORDERS

    envs = names()  # every --env's choices: the registered environments

    c = sub.add_parser("collect", help="collect a random-policy dataset")
    c.add_argument("env", choices=envs)
    c.add_argument(
        "--steps", type=int, default=None, help="transitions (default: the paper's: fetch 2M, maze 1M, cardio 60k)"
    )
    c.add_argument("--out", default=None, help="dataset folder (default data/ENV)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--workers", type=int, default=2)
    c.add_argument("--overwrite", action="store_true")
    c.add_argument(
        "--impassable",
        action="store_true",
        help="fetch, maze: collect among solid obstacles, each episode's drawn by the env and kept in "
        "meta.json (Cao et al.'s setting for the baselines, env.impassable=true; not the paper's)",
    )
    c.add_argument(
        "--episode-steps",
        type=int,
        default=None,
        help="steps per episode (default: the env's time limit, maze 300): longer walks, so that hindsight "
        "goals can lie further along one (with model.context_len; ours)",
    )
    c.set_defaults(fn=_collect)

    d = sub.add_parser("dataset", help="inspect and convert datasets")
    dsub = d.add_subparsers(dest="dcmd", required=True)
    i = dsub.add_parser("info", help="episodes, steps, lengths, state ranges, coverage")
    i.add_argument("path")
    i.add_argument("--json", action="store_true")
    i.add_argument("--map", default=None, metavar="PNG", help="draw where the data goes, with the evaluator's tasks")
    i.add_argument(
        "--reach", action="store_true", help="how often the data's own walks solve the evaluated (start, goal) tasks"
    )
    i.set_defaults(fn=_dataset_info)
    for name, fn, helptext in (
        ("relabel-stats", _dataset_relabel_stats, "z balance, box widths and counts, fallback rate"),
        ("relabel-samples", _dataset_relabel_samples, "record trajectories with hulls and boxes"),
    ):
        r = dsub.add_parser(name, help=helptext)
        r.add_argument("path")
        r.add_argument("--sampler", choices=PROMPT_SAMPLERS, default=None)
        r.add_argument("--config", default=None, help="a config YAML whose relabel section to use")
        r.add_argument("overrides", nargs="*", help="key=value overrides, e.g. relabel.w_max=0.2")
        if name == "relabel-stats":
            r.add_argument(
                "--coverage",
                action="store_true",
                help="compare the prompts' boxes with the evaluator's (width, crossing, z from geometry); "
                "cardio: how often the avoid state lies on the way from start to goal, z from the state",
            )
            r.add_argument(
                "--plot",
                default=None,
                metavar="PNG",
                help="with --coverage: draw relabeled vs evaluated boxes (cardio: where the avoid states lie, per z)",
            )
            r.add_argument("--json", action="store_true", help="with --coverage: print JSON")
            r.add_argument(
                "--batches",
                type=int,
                default=300,
                help="with --coverage, cardio: training batches to draw, as the trainer draws them",
            )
        if name == "relabel-samples":
            r.add_argument("--out", default="recordings/hulls.rrd")
            r.add_argument("-n", type=int, default=16, help="trajectories to record")
        r.set_defaults(fn=fn)
    st = dsub.add_parser(
        "stitch",
        help="far trips assembled from the data's own pieces, beside it (continuous envs; ours)",
        formatter_class=DefaultsHelp,
        description="Walks from a random data state to a random node of the data graph, `--hops` recorded "
        "steps at a time, each piece one that starts in the walk's current cube and gets nearer the goal "
        "(chosen by --order; radt/stitch.py). Written with the source's episodes first unless --alone.",
    )
    st.add_argument("path")
    st.add_argument("--out", required=True, help="the new dataset folder")
    st.add_argument("--episodes", type=int, default=None, help="walks to stitch (default: as many as the source has)")
    st.add_argument("--hops", type=int, default=8, help="recorded steps per piece")
    st.add_argument("--top", type=int, default=16, help="pieces to choose from (see --order)")
    st.add_argument("--goals", type=int, default=256, help="goal nodes drawn once, each walk's goal one of them")
    st.add_argument("--nodes", type=int, default=2000, help="the data graph's nodes (the planner's n_nodes)")
    st.add_argument(
        "--order",
        choices=STITCH_ORDERS,
        default=STITCH_ORDERS[0],
        help="velocity: of the pieces at the nearest velocities, the one that gets nearest the goal; "
        "progress: of the nearest-getting pieces, the nearest velocity (maze-stitched's data)",
    )
    st.add_argument("--seed", type=int, default=0)
    st.add_argument("--alone", action="store_true", help="write the stitched walks without the source's")
    st.add_argument("--overwrite", action="store_true")
    st.set_defaults(fn=_dataset_stitch)
    m = dsub.add_parser("export-minari", help="write the dataset as a Minari dataset (needs minari)")
    m.add_argument("path")
    m.add_argument("--dataset-id", default=None)
    m.set_defaults(fn=_dataset_export_minari)

    t = sub.add_parser("train", help="train RADT: radt-lab train CONFIG [key=value ...]")
    t.add_argument("config", nargs="?", default=None)
    t.add_argument("overrides", nargs="*")
    t.add_argument("--resume", default=None, metavar="RUN", help="continue a run directory exactly")
    t.set_defaults(fn=_train)

    # every option says its default (appended to each help that does not say it already)
    e = sub.add_parser(
        "eval",
        help="evaluate a run or checkpoint on a suite",
        formatter_class=DefaultsHelp,
        description="Roll the policy out on a suite's settings, `--episodes` episodes per setting and "
        "evaluation seed; MNC and SR per setting, mean ± std over the seeds (no ± with one "
        "seed). Results go to RUN/eval/SUITE-CKPT[-PROMPT].json/.md.",
    )
    e.add_argument(
        "target", help="a run directory (its chosen model.pt, else its newest checkpoint) or a checkpoint .pt"
    )
    e.add_argument(
        "--suite",
        default="default",
        choices=SUITES,
        help="default: the paper's zero-shot suite (fetch box widths 0.16-0.24, maze 1-20 avoid regions; "
        "cardio its visitation protocol); in_dist: the setting the policy was trained on",
    )
    e.add_argument("--episodes", type=int, default=60, help="episodes per setting and evaluation seed")
    e.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=[0],
        help="evaluation seeds (each draws its own tasks); with more than one, ± is the std over them",
    )
    e.add_argument(
        "--prompt",
        default="task",
        choices=PROMPTS,
        help="fetch and maze: ablate the prompt (z0: the env's boxes with z = 0; no-avoid: the goal "
        "alone), the cost still counts the env's boxes; stored under its own name",
    )
    e.add_argument(
        "--plan",
        default="none",
        choices=PLANS,
        help="graph (ours, beyond the paper): prompt the policy with waypoints planned over a graph of "
        "the data's states, around the avoid boxes (radt/plan.py)",
    )
    e.add_argument(
        "--plan-data",
        default=None,
        metavar="DATA",
        help="with --plan graph: the dataset to plan over (default: the one the policy was trained on)",
    )
    e.add_argument(
        "--starts",
        default="paper",
        metavar="|".join(CARDIO_START_SETS) + "|STATE,...",
        help="cardio: where the visitation protocol starts: the paper's three states, every stable "
        "attractor of the network (which scenarios this policy poses), or the states named "
        "(comma-separated, 15 genes of 0/1 each); stored under its own name",
    )
    e.add_argument(
        "--z-guidance",
        type=float,
        default=None,
        metavar="W",
        help="decode with z-guidance W (ours, model.z_guidance) instead of the checkpoint's own; "
        "stored under its own name (default: the checkpoint's)",
    )
    e.add_argument(
        "--action-gain",
        type=float,
        default=None,
        metavar="G",
        help="continuous actions: decode with the action scaled by G and clipped (ours, model.action_gain) "
        "instead of the checkpoint's own; stored under its own name (default: the checkpoint's)",
    )
    e.add_argument(
        "--record",
        action="store_true",
        help="write .rrd/.mcap recordings of the evaluation beside its results (default: off)",
    )
    e.add_argument("--out", default=None, help="where to write results (default: the run's eval/ folder)")
    e.set_defaults(fn=_eval)

    b = sub.add_parser("baseline", help="the paper's baselines: train one per setting, evaluate it")
    bsub = b.add_subparsers(dest="bcmd", required=True)
    bt = bsub.add_parser("train", help="radt-lab baseline train wgcsl --env maze [key=value ...]")
    bt.add_argument("algo", help="wgcsl, amlag or rbsl")
    bt.add_argument(
        "--env",
        choices=baseline_envs(),
        default=None,
        help=f"picks the preset configs/baselines/ALGO-ENV.yaml (default {DEFAULT_BASELINE_ENV})",
    )
    bt.add_argument("--config", default=None, help="a config YAML instead of the preset")
    bt.add_argument("overrides", nargs="*", help="key=value, e.g. env.n_avoid=3 train.steps=2000")
    bt.set_defaults(fn=_baseline_train)
    be = bsub.add_parser("eval", help="evaluate a baseline run on the setting it was trained for")
    be.add_argument("target", help="a baseline run directory or checkpoint .pt")
    be.add_argument("--episodes", type=int, default=60)
    be.add_argument("--seeds", type=int, nargs="+", default=[0])
    be.add_argument("--out", default=None, help="where to write results (default: the run's eval/ folder)")
    be.set_defaults(fn=_baseline_eval)

    tb = sub.add_parser(
        "table",
        help="the paper's Tables 1-2: RADT zero-shot and the retrained baselines, ours beside the paper's",
        description="radt-lab table fetch-widths|maze-counts: rows are the settings (box width, "
        "number of avoid regions); per method our MNC and SR next to the paper's. RADT's "
        "come from one `radt-lab eval --suite default` result, the baselines' from the "
        "finished baseline runs under --runs (mean ± std over training seeds).",
    )
    # no argparse `choices`: a bad kind gets the one-line error every other bad value gets
    tb.add_argument("kind", help="fetch-widths (Table 1) or maze-counts (Table 2)")
    tb.add_argument(
        "--runs", default="recordings", metavar="DIR", help="where the baseline run folders are (default recordings)"
    )
    tb.add_argument(
        "--radt",
        default=None,
        metavar="EVAL_JSON_OR_RUN",
        help="RADT's numbers: an eval JSON or a RADT run folder/name with a default-suite evaluation "
        "(default radt/checkpoints/ENV/eval.json, the shipped model)",
    )
    tb.add_argument("--plot", default=None, metavar="FILE.png", help="draw MNC and SR against the setting")
    tb.add_argument("--json", default=None, metavar="FILE", help="write the table as JSON")
    tb.add_argument("--out", default=None, metavar="FILE.md", help="write the markdown table to this file too")
    tb.set_defaults(fn=_table)

    fx = sub.add_parser("repair", help="rewrite a killed writer's .rrd/.mcap into a complete file")
    fx.add_argument("file")
    fx.add_argument("--out", default=None, help="default: NAME.repaired.SUFFIX beside it")
    fx.set_defaults(fn=_repair)
    u = sub.add_parser(
        "runs",
        help="list, find, tag, compare, plot and export runs",
        description="radt-lab runs [ROOT] [--where EXPR] [--sort KEY] | runs tag RUN TAG [--remove] | "
        "runs note RUN TEXT | runs compare RUN RUN ... | runs compare SWEEP [--out FILE.yaml] | "
        "runs plot RUN ... --out FILE.png | runs plot SWEEP --parallel --out FILE.png | "
        "runs export RUN ... --tensorboard DIR | --mlflow DIR. "
        "A RUN is a run directory, a run name under --root (or a sweep folder in it), or a "
        "unique prefix of one; a SWEEP is a folder of run folders or the name of one under --root.",
    )
    u.add_argument(
        "args",
        nargs="*",
        help="[ROOT] | tag RUN TAG | note RUN TEXT | compare RUN RUN ... | compare SWEEP | "
        "plot RUN ... | export RUN ...",
    )
    u.add_argument("--env", default=None, choices=envs, help="list only runs of this environment")
    u.add_argument(
        "--where",
        default=None,
        metavar="EXPR",
        help="filter: comparisons (=, !=, <, >, <=, >=) of columns and config keys joined by and/or, "
        'e.g. "env=maze and model.n_layer>=2 and tags=baseline"',
    )
    u.add_argument(
        "--sort",
        default="created",
        help="column or config key to sort by: name, env, preset, seed, steps, "
        "state, wall, chosen, mnc (best.mnc), sr (best.sr), created, sweep, "
        "or e.g. model.n_layer; runs lacking it go last (default created)",
    )
    u.add_argument("--reverse", action="store_true", help="sort descending")
    u.add_argument("--remove", action="store_true", help="tag: remove the tag instead of adding it")
    u.add_argument("--json", action="store_true", help="print JSON for scripts instead of a table")
    u.add_argument("--root", default="recordings", help="where RUN names are looked up (default recordings)")
    u.add_argument("--out", default=None, help="plot: the PNG to write; compare SWEEP: write the best config YAML")
    u.add_argument("--smooth", type=float, default=0.6, help="plot: EMA weight for training curves (0 = raw)")
    u.add_argument(
        "--parallel",
        action="store_true",
        help="plot SWEEP: parallel coordinates of the differing config keys against MNC and SR",
    )
    u.add_argument("--tensorboard", default=None, metavar="DIR", help="export: write TensorBoard event files here")
    u.add_argument(
        "--mlflow",
        default=None,
        metavar="DIR",
        help="export: into a local MLflow file store here "
        "(the mlflow extra); view with mlflow ui --backend-store-uri DIR",
    )
    u.set_defaults(fn=_runs)

    w = sub.add_parser(
        "sweep",
        help="a hyperparameter sweep on Ray Tune (pip install -e '.[sweep]')",
        description="Run (or resume: the same command again) the sweep a SWEEP.yaml describes; each "
        "trial is a run folder under ROOT/NAME/. See configs/sweeps/ and radt/sweep.py.",
    )
    w.add_argument("file", metavar="SWEEP.yaml")
    w.add_argument("--num-samples", type=int, default=None, help="random draws of the space (default: the file's)")
    w.add_argument("--address", default=None, help="join this Ray cluster (default: start a local Ray)")
    w.add_argument(
        "--max-concurrent",
        type=int,
        default=None,
        help="trials at once (default: the file's; 0: as the resources allow)",
    )
    w.add_argument("--num-cpus", type=int, default=None, help="local Ray: CPUs it may use (default: all cores)")
    w.set_defaults(fn=_sweep)


def main(argv: list[str] | None = None, parser: argparse.ArgumentParser | None = None) -> int:
    """Parse `argv` with `parser` (default: the pipeline's) and run its subcommand; an expected failure
    (a ValueError or OSError) is one `error:` line and status 2, Ctrl-C status 130."""
    parser = parser if parser is not None else build_parser()[0]
    # `key=value` overrides may come after options (`relabel-stats PATH --sampler contour relabel.w_max=0.2`),
    # which argparse's positionals cannot take once an option intervened: collect them here.
    args, extra = parser.parse_known_args(argv)
    if extra:
        # the leftovers belong to the subcommand's free list: `overrides` (key=value) or `args` (runs)
        target = "args" if hasattr(args, "args") else "overrides" if hasattr(args, "overrides") else None
        ok = (
            target is not None
            and not any(x.startswith("-") for x in extra)
            and (target == "args" or all("=" in x for x in extra))
        )
        if not ok:
            parser.error(f"unrecognized arguments: {' '.join(extra)}")
        setattr(args, target, list(getattr(args, target) or []) + extra)
    try:
        args.fn(args)
    except (ValueError, OSError) as e:  # OSError: a folder where a file was expected, no permission, ...
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
