"""Training's progress bar measures training (#27.4): its rate and ETA leave checkpoint evaluations out,
which show their own progress in episodes, and a preset's data.steps that is not the dataset's size is
said at the start."""

from __future__ import annotations

import re

from radt.config import load
from radt.runs import iter_metrics
from radt.train import train

TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "model.max_timestep=512",
    "train.batch_size=4",
    "train.threads=1",
    "relabel.w_max=0.4",
]


def _rate(text: str) -> float:
    """The last rate the bar printed, in steps per second."""
    value, unit = re.findall(r"([\d.]+)(step/s|s/step)", text)[-1]
    return float(value) if unit == "step/s" else 1.0 / float(value)


def test_the_bar_rate_is_the_training_rate_across_a_checkpoint_evaluation(tiny_maze, tmp_path, capsys):
    # two evaluations of 3 x 8 maze episodes each: far longer than the 40 tiny training steps around them
    cfg = load(
        "configs/maze-small.yaml",
        [
            f"data.path={tiny_maze.meta['path']}",
            f"run.root={tmp_path}",
            "train.steps=40",
            "train.log_every=10",
            "train.ckpt_every=20",
            "train.eval_episodes=8",
            *TINY,
        ],
    )
    run = train(cfg, progress=True)
    err = capsys.readouterr().err
    lines = list(iter_metrics(run / "metrics.jsonl"))
    train_lines = [x for x in lines if x["kind"] == "train"]
    eval_s = sum(x["eval_seconds"] for x in lines if x["kind"] == "eval")
    train_s = sum(10 / x["steps_per_s"] for x in train_lines)
    logged = 40 / train_s  # steps/s over the training windows (the one after step 20's evaluation included)
    assert eval_s > train_s  # the evaluations would swamp a rate that counted them
    bar = _rate(err)
    assert abs(bar - logged) <= 0.2 * logged, (bar, logged, eval_s, train_s)
    # and the window after the evaluation is a training window: its rate is of the others' order
    after = train_lines[2]["steps_per_s"]
    assert after > 0.5 * min(x["steps_per_s"] for x in train_lines[:2]), train_lines
    # the evaluation's own bar, counted in episodes (task, z0, no-avoid: 24 per checkpoint)
    assert re.search(r"evaluating step 20: *\d+%.*\| *\d+/24 \[", err), err[-2000:]
    # the preset's 1M transitions against the tiny dataset's 900: said once, at the start
    assert err.count("warning: data.steps=1000000") == 1
