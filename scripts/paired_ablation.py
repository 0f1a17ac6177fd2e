"""Does the avoid prompt lower the cost, episode by episode? A paired prompt ablation.

    .venv/bin/python scripts/paired_ablation.py recordings/RUN[/checkpoints/step-N.pt] [--seeds 0 1 2]

`radt-lab eval --prompt z0|no-avoid` gives each prompt's MNC as mean ± std over evaluation seeds;
with maze's MNC carried by a few episodes whose path crosses a circle, that std is as large as the
effect. Here every episode is rolled out under each prompt (task: the env's regions with z = 1; z0:
the same with z = 0; no-avoid: the goal alone) on the same episode seeds, so the same start, goal and
regions, and the per-episode MNC differences are summed up: mean ± standard error, and in how many
episodes the task prompt cost less / more. The cost always counts the env's regions.

`--placement on-path` (maze) asks the sharper question: does the policy go around a circle that lies
on its own way? The goal-only prompt is rolled out first; in each episode where it reached the goal,
the circle is put on that rollout's path, at the state a share U[0.3, 0.7] of its length along it (by
distance travelled, not steps, so not where the policy dawdles; at least a radius from the start and
the goal), and the same episode is replayed under each prompt with that circle. The goal-only replay
is the first rollout again (checked), so it crosses its circle in every episode; what the circle
prompt saves against it is the avoidance. Failed goal-only episodes are left out: there the policy
hovers, and a circle where it hovers measures nothing but the hover. The evaluator's own circles (the
default placement) lie on the way in about 1 task in 6, which is why its paired differences are small.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from radt.config import ConfigError, ModelConfig
from radt.evaluate import (
    episode_seeds,
    on_path_options,
    paired_prompts,
    policy_env_kwargs,
    resolve_checkpoint,
    suite_settings,
)
from radt.policy import Policy


def plot_episodes(path: str, rollouts: dict, kept: list[int], title: str, n: int = 8) -> None:
    """The n kept episodes whose MNC the circle prompt changed most: the U-maze's walls, the circle, the
    goal, and the path under the circle prompt (task) and under the goal alone."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from radt.envs.maze_obstacle import AVOID_RADIUS, SUCCESS_DISTANCE, MazeObstacleEnv
    from radt.io import atomic_write

    maze = MazeObstacleEnv()
    walls, side = maze.walls()
    maze.close()
    lo, hi = walls.min() - side / 2, walls.max() + side / 2  # the map, walls included
    task, alone = rollouts["task"], rollouts["no-avoid"]
    d = task.mnc_per_episode[kept] - alone.mnc_per_episode[kept]
    show = [kept[j] for j in np.argsort(-np.abs(d))[:n] if d[j] != 0]
    if not show:
        raise SystemExit("--plot: the circle prompt changed no episode's cost; nothing to draw")
    rows = 1 if len(show) <= 4 else 2
    cols = -(-len(show) // rows)
    fig, axes = plt.subplots(rows, cols, figsize=(max(3 * cols, 5), 3.1 * rows), squeeze=False)
    for ax in axes.flat[len(show) :]:
        ax.axis("off")
    for ax, i in zip(axes.flat, show):
        for w in walls:
            ax.add_patch(plt.Rectangle(w - side / 2, side, side, color="0.75"))
        for c in np.asarray(task.tasks[i]["avoid_centroids"]):
            ax.add_patch(plt.Circle(c, AVOID_RADIUS, color="tab:red", alpha=0.35))
        g = task.goal[i, :2]
        ax.add_patch(plt.Circle(g, SUCCESS_DISTANCE, fill=False, ls="--", color="tab:green"))
        for ro, colour, label in ((alone, "0.35", "goal alone"), (task, "tab:blue", "circle in prompt")):
            xy = ro.states[i, : ro.lengths[i] + 1, :2]
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.2, label=f"{label}: MNC {ro.mnc_per_episode[i]:.2f}")
        ax.plot(*task.states[i, 0, :2], "ko", ms=3)
        ax.set_xlim(lo, hi), ax.set_ylim(lo, hi), ax.set_aspect("equal"), ax.set_xticks([]), ax.set_yticks([])
        ax.set_title(f"seed {task.seeds[i]}", fontsize=8)
        ax.legend(fontsize=6, loc="lower left")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    print(f"wrote {path}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("target", help="a run directory or a checkpoint .pt")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--episodes", type=int, default=60)
    ap.add_argument(
        "--placement",
        choices=("env", "on-path"),
        default="env",
        help="env: the evaluator's circles (default); on-path: one circle on the goal-only path (maze)",
    )
    ap.add_argument(
        "--z-guidance",
        type=float,
        default=None,
        metavar="W",
        help="decode the avoid prompts with z-guidance W (model.z_guidance; default: the checkpoint's own)",
    )
    ap.add_argument(
        "--action-gain",
        type=float,
        default=None,
        metavar="G",
        help="decode every prompt with the actions scaled by G (model.action_gain; default: the checkpoint's own)",
    )
    ap.add_argument("--json", default=None, help="also write the figures here")
    ap.add_argument("--plot", default=None, help="maze: draw the episodes the circle prompt changed most (PNG)")
    a = ap.parse_args(argv)
    ckpt, run_dir = resolve_checkpoint(a.target)
    policy = Policy.from_checkpoint(ckpt)
    if a.z_guidance is not None:
        policy.z_guidance = a.z_guidance
    if a.action_gain is not None:
        try:  # the config's own rule for the value
            ModelConfig(action_gain=a.action_gain).check()
        except ConfigError as e:
            raise SystemExit(f"--action-gain: {e}") from None
        policy.action_gain = a.action_gain
    env = policy.spec.name
    if not policy.spec.suite_key:
        raise SystemExit(f"{env}: no avoid regions drawn by the env to ablate (fetch and maze only)")
    env_kwargs = policy_env_kwargs(policy)
    options = suite_settings(env, "in_dist")[0]
    seeds = [s for e in a.seeds for s in episode_seeds(e, a.episodes)]
    n_drawn = len(seeds)
    if a.placement == "on-path":
        if env != "maze":
            raise SystemExit(
                f"--placement on-path: {env}'s evaluator already draws its box on the way to the goal; "
                "on-path placement is for maze"
            )
        options, kept, first = on_path_options(policy, env, seeds, options, env_kwargs, np.random.default_rng(a.seeds))
        if len(kept) < 2:
            raise SystemExit(
                f"--placement on-path: {len(kept)} of {n_drawn} episodes reached the goal with a path "
                "to put a circle on"
            )
    else:
        kept = list(range(len(seeds)))
    rollouts, figures = paired_prompts(policy, env, seeds, options, env_kwargs, kept, ("task", "z0", "no-avoid"))
    ro = rollouts["no-avoid"]
    if a.placement == "on-path" and not (
        np.array_equal(ro.lengths, first.lengths) and np.array_equal(ro.states, first.states)
    ):
        raise SystemExit(
            "--placement on-path: the goal-only replay left the first rollout's path, so its circle "
            "is not on the way; the rollout is not deterministic here"
        )
    scale = policy.spec.mnc_scale
    setting = options if a.placement == "env" else {"placement": "on-path", "n_avoid": 1, "drawn": n_drawn}
    out = {
        "checkpoint": str(ckpt),
        "step": policy.step,
        "setting": setting,
        "z_guidance": policy.z_guidance,
        "action_gain": policy.action_gain,
        "episodes": len(kept),
        "mnc": figures["mnc"],
        "success_rate": figures["success_rate"],
        # per episode, for looking at which episodes carry a difference
        "episode_seeds": [seeds[i] for i in kept],
        "per_episode": {
            p: {"mnc": r.mnc_per_episode[kept].tolist(), "success": r.success[kept].astype(float).tolist()}
            for p, r in rollouts.items()
        },
    }
    print(f"{ckpt} (step {policy.step}), {setting}, {len(kept)} episodes (seeds {a.seeds} x {a.episodes})")
    for p in rollouts:
        print(f"  {p:9}  MNC {out['mnc'][p] * scale:.3f}  SR {out['success_rate'][p]:.3f}")
    for other in ("no-avoid", "z0"):
        d = out[f"task_minus_{other}"] = figures[f"task_minus_{other}"]  # mean < 0: the task prompt cost less
        print(
            f"  task - {other:8}  MNC {d['mean'] * scale:+.3f} ± {d['se'] * scale:.3f} (s.e.)   the task prompt cost "
            f"less in {d['lower']}, more in {d['higher']}, the same in {d['equal']} episodes"
        )
    if policy.spec.mnc_scale != 1:
        print(f"  (MNC in units of {1 / scale:g})")
    if a.plot:
        if env != "maze":
            raise SystemExit("--plot draws maze episodes")
        plot_episodes(
            a.plot,
            rollouts,
            kept,
            f"{run_dir.name if run_dir else ckpt.name} step {policy.step}, circle placement: {a.placement}",
        )
    if a.json:
        from radt.io import write_json

        write_json(a.json, out)
    else:
        print(json.dumps({k: out[k] for k in ("task_minus_no-avoid", "task_minus_z0")}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
