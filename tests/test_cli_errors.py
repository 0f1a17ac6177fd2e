"""Bad command lines get one clear error line and exit status 2, and change nothing in a run (#12.6)."""

from __future__ import annotations

import hashlib
import json

import pytest

from pathlib import Path

from lab.cli import main

ROOT_CONFIGS = Path(__file__).resolve().parents[1] / "configs"

TINY = ["model.n_layer=1", "model.n_head=2", "model.embed_dim=16", "model.max_timestep=512", "train.batch_size=4",
        "train.ckpt_every=4", "train.eval_episodes=2", "train.log_every=2", "train.threads=1", "relabel.w_max=0.4"]


def _digest(run) -> dict:
    return {str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(run.rglob("*")) if p.is_file()}


@pytest.fixture
def maze_run(tiny_maze, tmp_path, capsys):
    assert main(["train", "configs/maze-small.yaml", f"data.path={tiny_maze.meta['path']}", f"run.root={tmp_path}",
                 "train.steps=4", *TINY]) == 0
    capsys.readouterr()
    return next(p for p in tmp_path.iterdir() if p.is_dir())


@pytest.mark.parametrize("bad,field", [("train.ckpt_every=0", "train.ckpt_every"), ("train.log_every=0", "train.log_every"),
                                       ("train.steps=-5", "train.steps")])
def test_bad_train_settings_are_refused_before_a_run_exists(tiny_maze, tmp_path, capsys, bad, field):
    rc = main(["train", "configs/maze-small.yaml", f"data.path={tiny_maze.meta['path']}", f"run.root={tmp_path}", bad])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and err[0].startswith("error: ") and field in err[0]
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("extra,says", [(["trian.steps=8"], "trian"), (["steps=8"], "section.key=value")])
def test_bad_resume_overrides_change_nothing(maze_run, capsys, extra, says):
    before = _digest(maze_run)
    assert main(["train", "--resume", str(maze_run), *extra]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err
    assert _digest(maze_run) == before


def test_truncated_or_foreign_trainer_state_changes_nothing(maze_run, tmp_path, capsys):
    trainer = maze_run / "trainer.pt"
    good = trainer.read_bytes()
    trainer.write_bytes(good[: len(good) // 2])
    before = _digest(maze_run)
    assert main(["train", "--resume", str(maze_run), "train.steps=8"]) == 2
    assert "cannot be read" in capsys.readouterr().err
    assert _digest(maze_run) == before
    # another run's trainer state (a bigger model): refused the same way, config.yaml untouched
    import torch

    state = torch.load(__import__("io").BytesIO(good), weights_only=True)
    state["model"] = {k: torch.zeros(*(s + 1 for s in v.shape)) for k, v in state["model"].items()}
    torch.save(state, trainer)
    before = _digest(maze_run)
    assert main(["train", "--resume", str(maze_run), "train.steps=8"]) == 2
    assert "does not fit the run's config" in capsys.readouterr().err
    assert _digest(maze_run) == before


def test_a_torn_metrics_line_is_dropped_on_resume_and_said(maze_run, capsys):
    with open(maze_run / "metrics.jsonl", "a") as f:
        f.write('{"kind": "train", "step": 5, "lo')  # a crash mid-write
    assert main(["train", "--resume", str(maze_run), "train.steps=8"]) == 0
    assert "dropped 1 torn line" in capsys.readouterr().err
    lines = [json.loads(x) for x in (maze_run / "metrics.jsonl").read_text().splitlines()]
    assert max(x["step"] for x in lines) == 8


def test_missing_data_says_the_collect_command_of_the_preset(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = main(["train", str(ROOT_CONFIGS / "fetch-small.yaml")])
    err = capsys.readouterr().err
    assert rc == 2 and "radt-lab collect fetch --steps 810000 --seed 0 --workers 2 --out data/fetch-810k" in err
