"""`radt-lab eval`: a checkpoint or run evaluated, its results stored and printed.

    run("recordings/<run>", suite="default", seeds=(0, 1, 2))                 # eval/default-model.json, .md
    run("recordings/<run>", suite="in_dist", prompt="no-avoid")               # eval/in_dist-model-no-avoid.*
    run("radt/checkpoints/maze/model.pt", plan="graph", record=True)          # + .rrd/.mcap, planned

The evaluation itself is radt.evaluate's (it returns dicts and prints nothing); this command resolves
the run folder, opens the recorders, writes the JSON and the markdown table atomically and prints.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

from radt.config import ConfigError, ModelConfig
from radt.envs import entry as env_entry, suite_settings
from radt.evaluate import (
    PLANS,
    data_planner,
    evaluate,
    markdown_table,
    policy_env_kwargs,
    resolve_checkpoint,
    starts_suffix,
)
from radt.io import atomic_write, write_json
from radt.policy import Policy
from radt.record.wiring import eval_recorder


def run(
    target: str | Path,
    suite: str = "default",
    episodes: int = 60,
    seeds=(0,),
    record: bool = False,
    out: str | Path | None = None,
    print_table: bool = True,
    prompt: str = "task",
    plan: str = "none",
    plan_data: str | Path | None = None,
    starts: str = "paper",
    z_guidance: float | None = None,
    action_gain: float | None = None,
) -> dict[str, Any]:
    """Evaluate, store metrics JSON and the markdown table in the run's eval/ folder, print the table.
    A prompt ablation (`prompt` other than "task"), a planned evaluation (`plan` "graph": waypoints
    over the data graph of `plan_data`, radt.plan) and a decoding other than the checkpoint's own
    (`z_guidance`, `action_gain`: model.z_guidance / model.action_gain) are stored under their own names."""

    if plan not in PLANS:
        raise ValueError(f"plan: {plan!r}; expected one of {PLANS}")
    suffix = starts_suffix(starts)  # a bad value fails here, before the checkpoint loads
    decoding = {k: v for k, v in (("z_guidance", z_guidance), ("action_gain", action_gain)) if v is not None}
    for key, value in decoding.items():  # the config's own check of each value, named by its flag
        try:
            ModelConfig(**{key: value}).check()
        except ConfigError as e:
            raise ValueError(f"--{key.replace('_', '-')}: {e}") from None
    ckpt, run_dir = resolve_checkpoint(target)
    policy = Policy.from_checkpoint(ckpt)
    if policy.spec.discrete and decoding.get("action_gain", 1.0) != 1.0:
        raise ValueError(f"--action-gain: {policy.spec.name} has discrete actions; the gain scales continuous ones")
    for key, value in decoding.items():  # Policy reads both at every step: set, they decode this evaluation
        setattr(policy, key, float(value))
    decoding = {k: v for k, v in decoding.items() if float(v) != float(getattr(policy.model.cfg, k))}
    env = policy.spec.name
    env_kwargs = policy_env_kwargs(policy)
    out_dir = Path(out) if out else (run_dir / "eval" if run_dir else ckpt.parent / "eval")
    planner, plan_info = None, None
    if plan == "graph":
        # the graph is cached beside a run's evaluations (not in git); a loose checkpoint's only in memory
        planner, plan_info = data_planner(policy, plan_data, cache_dir=out_dir if run_dir or out else None)
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = (
        f"{suite}-{ckpt.stem}"
        + ("" if prompt == "task" else f"-{prompt}")
        + ("" if plan == "none" else f"-plan-{plan}")
        + "".join(f"-{k}-{v:g}" for k, v in decoding.items())
        + suffix
    )
    recorder, on_rollouts = None, None
    if record:
        recorder, on_rollouts = eval_recorder(out_dir / stem, policy, ckpt)
    from tqdm import tqdm

    # one tick per batch of episodes; the cardio protocol's count depends on its goals and starts
    n_batches = None if env_entry(env).protocol and suite != "in_dist" else len(seeds) * len(suite_settings(env, suite))
    bar = tqdm(
        total=n_batches,
        desc=f"eval {env} {suite}" + ("" if prompt == "task" else f" ({prompt})"),
        unit="batch",
        disable=not print_table,
        dynamic_ncols=True,
    )
    try:
        result = evaluate(
            policy,
            env,
            suite=suite,
            episodes=episodes,
            seeds=seeds,
            env_kwargs=env_kwargs,
            on_rollouts=_Counting(on_rollouts, bar),
            prompt=prompt,
            planner=planner,
            starts=starts,
        )
    finally:
        bar.close()
        if recorder is not None:
            recorder.close()
    result["checkpoint"] = str(ckpt)
    result["step"] = policy.step
    result["decoding"] = {"z_guidance": policy.z_guidance, "action_gain": policy.action_gain}
    if plan_info is not None:
        result["plan"] = plan_info
    table = markdown_table(result)
    write_json(out_dir / f"{stem}.json", result)
    what = (
        ("" if prompt == "task" else f", prompt {prompt}")
        + "".join(
            f", decoded with {k} {v:g} (the checkpoint's own: {getattr(policy.model.cfg, k):g})"
            for k, v in decoding.items()
        )
        + (
            ""
            if plan == "none"
            else f", waypoints planned over the data graph of {plan_info['data']} (ours, not RADT's)"
        )
    )
    text = f"# {env} {suite}{what} — {ckpt}\n\n{table}\n"
    atomic_write(out_dir / f"{stem}.md", lambda f: f.write(text), mode="w")
    if print_table:
        print(table)
        written = [out_dir / f"{stem}{suffix}" for suffix in (".json", ".md", ".rrd", ".mcap")]
        print("\nwrote " + ", ".join(str(p) for p in written if p.exists()))
    return result


class _Counting:
    """An on_rollouts hook that also advances a progress bar, passing through what the wrapped
    recorder asks of the rollouts (attention, captures)."""

    def __init__(self, inner: Callable | None, bar):
        self.inner, self.bar = inner, bar
        self.wants_attention = getattr(inner, "wants_attention", False)
        self.capture = getattr(inner, "capture", None)

    def __call__(self, *args):
        if self.inner is not None:
            self.inner(*args)
        self.bar.update(1)
