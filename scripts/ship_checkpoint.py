"""Ship a trained run's chosen checkpoint as the lab's default for its env, with its evaluation.

    .venv/bin/python scripts/ship_checkpoint.py recordings/fetch-small-s0-... [--seeds 0 1 2]

Runs `radt-lab eval RUN --suite default` (the paper's zero-shot suite) and writes, next to the
checkpoint in radt/checkpoints/<env>/: model.pt, eval.json, eval.md and MODEL_CARD.md (config,
dataset, steps, wall time, the selection, and the evaluation table with the command that made it), and
for a continuous state plan-graph.npz (the data graph the lab's Plan waypoints box plans over).
For fetch and maze the card also holds the prompt ablations (`--prompt z0`, `--prompt no-avoid`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from omegaconf import OmegaConf

from radt.config import flatten, from_dict, load as load_config, to_dict
from radt.data.dataset import Dataset
from radt.envs import spec as env_spec
from radt.cli.evaluate import run as run_eval
from radt.evaluate import ablation_table, markdown_table
from radt.io import torch_save, write_json
from radt.policy import read_checkpoint
from radt.runs import RunDir

ROOT = Path(__file__).resolve().parents[1]


def preset_overrides(cfg: dict, preset: str) -> dict:
    """The run's config values that differ from configs/<preset>.yaml's (both with the defaults filled
    in): what the command line added to the preset. Run-bookkeeping keys (run.*) are left out."""
    path = ROOT / "configs" / f"{preset}.yaml"
    if not path.exists():
        return {}
    base = flatten(to_dict(load_config(path)))
    ran = flatten(to_dict(from_dict(cfg)))
    return {k: v for k, v in ran.items() if not k.startswith("run.") and base.get(k) != v}


# the config entries that name files: a run records them as it was started (absolute or relative to
# where it ran); a shipped checkpoint is read from a clone anywhere, and `--plan graph` plans over its
# data.path, so inside this project they ship relative to its root
PATH_KEYS = (("data", "path"), ("train", "init_from"), ("run", "root"))


def project_paths(cfg: dict) -> dict:
    """A copy of config dict `cfg` whose PATH_KEYS that lie inside this project are relative to its root."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in cfg.items()}
    for section, key in PATH_KEYS:
        value = (out.get(section) or {}).get(key)
        if value and Path(value).is_absolute() and Path(value).is_relative_to(ROOT):
            out[section][key] = str(Path(value).relative_to(ROOT))
    return out


def with_decoding(source: Path, decode: dict[str, float]) -> Path:
    """A copy of checkpoint `source` beside it whose config carries the decoding choices `decode`
    (model.z_guidance, model.action_gain), named after them; the source is left as it was. A value the
    config refuses stops here, before anything is written."""
    ckpt = read_checkpoint(source)
    ckpt["config"]["model"].update({k: float(v) for k, v in decode.items()})
    try:
        from_dict(ckpt["config"])
    except ValueError as e:
        raise SystemExit(f"{', '.join('--' + k.replace('_', '-') for k in decode)}: {e}") from None
    path = source.with_name(source.stem + "".join(f"-{k}-{v:g}" for k, v in decode.items()) + ".pt")
    torch_save(path, ckpt)
    return path


def curve_table(evals: list[dict], mnc_scale: float = 1.0) -> str:
    """The checkpoint evaluations of a run (its metrics.jsonl eval lines) as a markdown table: MNC, SR, the
    ablations' MNC, and for maze the SR of the longest trips (success_rate_trip_<cells>) and the on-path
    paired ablation (on_path_task_minus_no_avoid ± s.e.), where the run logged them. MNC values are
    multiplied by `mnc_scale` (the spec's: maze reports in 1e-2), which the headers then name."""
    unit = f" (1e{-round(math.log10(mnc_scale))})" if mnc_scale != 1 else ""
    gate = lambda e, k: f"{e[k] * mnc_scale:.4f}" if k in e else "-"  # noqa: E731
    longest = max(
        [int(k.rsplit("_", 1)[1]) for e in evals for k in e if k.startswith("success_rate_trip_")], default=None
    )
    on_path = any("on_path_task_minus_no_avoid" in e for e in evals)
    head = (
        ["step", f"MNC{unit}", "SR", f"MNC z0{unit}", f"MNC no-avoid{unit}"]
        + ([f"SR {longest}-cell trips"] if longest is not None else [])
        + ([f"on-path task - no-avoid{unit} (± s.e.)"] if on_path else [])
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for e in evals:
        row = [str(e["step"]), gate(e, "mnc"), f"{e['success_rate']:.3f}", gate(e, "mnc_z0"), gate(e, "mnc_no_avoid")]
        if longest is not None:
            key = f"success_rate_trip_{longest}"  # a rate, not an MNC: never scaled
            row.append(f"{e[key]:.4f}" if key in e else "-")
        if on_path:
            row.append(
                f"{e['on_path_task_minus_no_avoid'] * mnc_scale:+.4f} ± "
                f"{e['on_path_task_minus_no_avoid_se'] * mnc_scale:.4f}"
                if "on_path_task_minus_no_avoid" in e
                else "-"
            )
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("run")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument(
        "--ablation-suite",
        choices=("default", "in_dist"),
        default="default",
        help="where the z0 / no-avoid ablations run: the whole suite, or its training setting only "
        "(maze's 19 circle counts three times over take an hour of a busy 2-core CPU)",
    )
    ap.add_argument(
        "--checkpoint",
        default=None,
        help="ship this checkpoint of the run (e.g. checkpoints/step-009000.pt) instead of the one "
        "training chose (chosen.json); the card names it and says why it was not the chosen one",
    )
    ap.add_argument("--why", default="", help="with --checkpoint: the reason, for the card")
    ap.add_argument(
        "--z-guidance",
        type=float,
        default=None,
        help="model.z_guidance written into the shipped checkpoint's config: a decoding choice "
        "(ours, radt.policy), evaluated as shipped",
    )
    ap.add_argument(
        "--action-gain",
        type=float,
        default=None,
        help="model.action_gain written into the shipped checkpoint's config: a decoding choice "
        "(ours, radt.policy: continuous actions scaled and clipped), evaluated as shipped",
    )
    a = ap.parse_args(argv)
    run = Path(a.run)
    decode = {k: v for k, v in (("z_guidance", a.z_guidance), ("action_gain", a.action_gain)) if v is not None}
    rd = RunDir(run)
    status = rd.read_status()
    if status.get("state") != "finished":
        raise SystemExit(f"{run}: state {status.get('state')!r}; ship only finished runs")
    info, chosen, cfg = rd.read_info(), rd.read_chosen(), project_paths(rd.read_config())
    if chosen is None:
        raise SystemExit(f"{run}: no chosen.json; ship only runs whose training chose a checkpoint")
    env = info["env"]
    source = rd.model
    chosen_line = f"step {chosen['step']} (lowest MNC among checkpoints within 0.05 of the best SR, appendix B.2)"
    if a.checkpoint:
        source = run / a.checkpoint
        step = read_checkpoint(source)["step"]
        chosen_line = (
            f"step {step}, named for shipping (`--checkpoint {a.checkpoint}`"
            + (f": {a.why}" if a.why else "")
            + f"); the training rule chose step {chosen['step']}"
        )
    if decode:  # the checkpoint that ships carries its decoding choices: write them, evaluate it so
        source = with_decoding(source, decode)
        cfg["model"].update({k: float(v) for k, v in decode.items()})
    target = run if source == rd.model else source
    result = run_eval(target, suite="default", episodes=a.episodes, seeds=a.seeds, print_table=False)
    table = markdown_table(result)
    ablation = ""
    sp = env_spec(env)
    if sp.suite_key:  # cardio's protocol is itself a with/without-avoid-token comparison
        by_prompt = {"task": result}
        if a.ablation_suite == "in_dist":  # the task's first setting is the training setting
            by_prompt["task"] = dict(result, settings=result["settings"][:1])
        for prompt in ("z0", "no-avoid"):
            by_prompt[prompt] = run_eval(
                target, suite=a.ablation_suite, episodes=a.episodes, seeds=a.seeds, print_table=False, prompt=prompt
            )
        ablation = (
            f"\n## Does it read the prompt? (`radt-lab eval {run.name} --suite {a.ablation_suite} --prompt P`)\n\n"
            "task: the env's goal and boxes with z = 1; z0: the same boxes with z = 0; no-avoid: the goal "
            "alone. The cost counts the env's boxes in all three, so a model that avoids has a lower MNC "
            "with `task` than with the other two.\n\n" + ablation_table(by_prompt) + "\n"
        )
    dest = ROOT / "radt" / "checkpoints" / env
    dest.mkdir(parents=True, exist_ok=True)
    shipped = read_checkpoint(source)
    shipped["config"] = project_paths(shipped["config"])
    torch_save(dest / "model.pt", shipped)
    write_json(dest / "eval.json", result)
    (dest / "eval.md").write_text(table + "\n")
    dataset = Dataset.load(ROOT / cfg["data"]["path"])  # a relative path is the project's
    meta = dataset.meta
    if not sp.discrete:  # the lab's Plan waypoints box plans over the training data's graph (radt.plan)
        from radt.plan import PlanConfig, graph_for, write_graph

        write_graph(graph_for(dataset, sp, PlanConfig()), dest / "plan-graph.npz")
    evals, trains = list(rd.read_metrics("eval")), list(rd.read_metrics("train"))
    curve = curve_table(evals, sp.mnc_scale)
    last = trains[-1] if trains else {}
    seeds = " ".join(map(str, a.seeds))
    notes = ""
    # the decoding choices were written at shipping, not trained with: the notes below name them
    overrides = {
        k: v for k, v in preset_overrides(cfg, info["preset"]).items() if k.removeprefix("model.") not in decode
    }
    if overrides:
        notes += (
            "\nTrained with these settings changed from the preset (the full config is below):\n\n"
            + "\n".join(f"- `{k}={v}`" for k, v in overrides.items())
            + "\n"
        )
        if cfg["train"].get("init_from"):
            notes += (
                f"\nIts weights started from `{cfg['train']['init_from']}` (`train.init_from`), so it is a "
                "continuation of that run, whose own config is in its run folder.\n"
            )
    if "loss_reduction" not in cfg["train"]:
        notes += (
            "\nTrained before `train.loss_reduction` existed, so with the per-step mean of the loss "
            "(`loss_reduction: step`), not today's per-trajectory default.\n"
        )
    if a.action_gain is not None:
        notes += (
            f"\nDecoded with action gain {a.action_gain:g} (`model.action_gain`, ours, not the paper's: the "
            "action head's output multiplied by it and clipped to [-1, 1]; the MSE head regresses the mean of "
            "the random data's actions, the goal's direction at a fraction of full speed, and the gain restores "
            "the pace). Written into the shipped checkpoint like the guidance.\n"
        )
    if a.z_guidance is not None:
        notes += (
            f"\nDecoded with z-guidance {a.z_guidance:g} (`model.z_guidance`, ours, not the paper's: each episode "
            "with an avoid token is also decoded with z flipped, and the action read from logits + w (logits - "
            "logits with z flipped); written into the shipped checkpoint, so every rollout of it, the lab's too, "
            "decodes this way). The checkpoint evaluations during training below were decoded without it.\n"
        )
    trip_note = (
        "\nA trip's length is the cells a shortest path along the U's corridor steps through from the "
        "start's cell to the goal's; the longest trips run from one arm's end to the other.\n"
        if sp.cell_map
        else ""
    )
    card = f"""# radt-lab checkpoint: {env} ({info["preset"]})

The lab's default policy for `{env}` (`radt-lab serve --env {env}`). Made by this project's own
`radt-lab train configs/{info["preset"]}.yaml` on a 2-core CPU, no GPU; evaluated by
`radt-lab eval {run.name} --suite default --episodes {a.episodes} --seeds {seeds}`.

| | |
|---|---|
| run | `{run.name}` |
| git revision | `{info["git_revision"]}` |
| dataset | `{meta["dataset_id"]}` ({meta["episodes"]:,} episodes, {meta["steps"]:,} steps, seed {meta["seed"]}) |
| model | {cfg["model"]["n_layer"]} layers, {cfg["model"]["n_head"]} heads, d_h {cfg["model"]["embed_dim"]}, adelta {cfg["model"]["adelta"]} |
| training | {status["step"]:,} steps of batch {cfg["train"]["batch_size"]}, lr {cfg["train"]["lr"]} ({cfg["train"]["scheduler"]}), sampler `{cfg["relabel"]["sampler"]}`, relabel mode `{cfg["relabel"]["mode"]}`, random-prefix goals {cfg["relabel"]["random_prefix"]}, box-free prompts {cfg["relabel"].get("box_free_fraction", 0.0):.0%}, box token `{cfg["model"].get("box_token", "full")}`, box-relative states {cfg["model"].get("box_relative", False)} |
| wall time | {status.get("wall_time", 0) / 60:.1f} min |
| final losses | action {last.get("action_loss", float("nan")):.4f}, avoid-awareness {last.get("avoid_loss", float("nan")):.4f} |
| chosen checkpoint | {chosen_line} |

{notes}
## Evaluation (z = 1, {result["episodes"]} episodes per setting, mean ± std over evaluation seeds {seeds})

{table}
{trip_note}
{ablation}
## Checkpoint evaluations during training ({cfg["train"]["eval_episodes"]} episodes, in-distribution)

{curve}

## Config

```yaml
{OmegaConf.to_yaml(OmegaConf.create(cfg)).strip()}
```
"""
    (dest / "MODEL_CARD.md").write_text(card)
    print(card)
    return 0


if __name__ == "__main__":
    sys.exit(main())
