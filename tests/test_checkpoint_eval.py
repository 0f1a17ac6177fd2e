"""What a training run's checkpoint evaluations log beyond MNC and SR: per trip length, on-path."""

import json

import pytest

from radt.config import ConfigError, load
from radt.train import train

TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "model.max_timestep=512",
    "train.batch_size=4",
    "train.ckpt_every=4",
    "train.eval_episodes=3",
    "train.log_every=2",
    "train.threads=1",
    "relabel.w_max=0.4",
]


def test_maze_checkpoints_log_trip_lengths_and_the_on_path_ablation(tiny_maze, tmp_path, one_torch_thread):
    cfg = load(
        "configs/maze-small.yaml",
        [
            f"data.path={tiny_maze.meta['path']}",
            f"run.root={tmp_path}",
            "train.steps=4",
            "train.eval_on_path=true",
            *TINY,
        ],
    )
    run = train(cfg, progress=False)
    (ev,) = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines() if '"eval"' in x]
    trips = sorted(int(k.rsplit("_", 1)[1]) for k in ev if k.startswith("episodes_trip_"))
    assert trips and sum(ev[f"episodes_trip_{d}"] for d in trips) == 3
    assert all(0 <= ev[f"success_rate_trip_{d}"] <= 1 and f"mnc_trip_{d}" in ev for d in trips)
    # the on-path measurement ran: on the episodes its goal-only rollout finished (none, for 4 steps of training)
    assert "on_path_episodes" in ev and ev["on_path_seconds"] >= 0 and "on_path_error" not in ev
    if ev["on_path_episodes"] >= 2:
        assert {"on_path_task_minus_no_avoid", "on_path_task_minus_no_avoid_se"} <= set(ev)


def test_on_path_evaluation_is_for_maze():
    with pytest.raises(ConfigError, match="eval_on_path"):
        load("configs/fetch-small.yaml", ["train.eval_on_path=true"])
