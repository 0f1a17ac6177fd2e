"""TensorBoard export (radt.runs.export): event files written by tensorboardX, read back by TensorBoard's
own EventAccumulator (tensorboard is in the dev extra)."""

import json

import pytest

from lab import cli
from radt import runs
from run_factory import make_run


def read_back(folder):
    """{tag: [(step, value, wall_time)]} as TensorBoard reads the event files in `folder`."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(folder))
    acc.Reload()
    return {tag: [(s.step, s.value, s.wall_time) for s in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_export_round_trips_the_runs_scalars(tmp_path):
    run = make_run(tmp_path / "runs", "a", steps=(10, 20), ablations=True)
    with open(run / "metrics.jsonl", "a") as f:  # a step a resume redid: its latest line wins
        f.write(json.dumps({"kind": "train", "step": 20, "loss": 7.0, "wall_time": 99.0}) + "\n")
    (path,) = runs.export_tensorboard([run], tmp_path / "tb")
    assert path.parent == tmp_path / "tb" / "a" and path.name.startswith("events.out.tfevents.")
    got = read_back(path.parent)
    values = {tag: {step: v for step, v, _ in pts} for tag, pts in got.items()}
    assert values["train/loss"] == {10: pytest.approx(0.1), 20: 7.0} and 20 not in values["train/lr"]
    assert values["eval/mnc"] == {10: pytest.approx(0.05), 20: pytest.approx(0.03)}
    assert values["eval/success_rate"][20] == pytest.approx(0.52) and values["eval/mnc_z0"][20] == pytest.approx(0.23)
    # wall times: the run's start plus the train line's wall_time; eval lines take their train line's
    start = runs.export.run_start(runs.RunDir(run))
    walls = {(tag.split("/")[0], step): w for tag, pts in got.items() for step, _, w in pts}
    assert walls[("train", 10)] == pytest.approx(start + 12.5 * 10 / 20)
    assert walls[("eval", 20)] == walls[("train", 20)] == pytest.approx(start + 99.0)
    # exporting again rewrites the same file, and leaves nothing else behind
    assert runs.export_tensorboard([run], tmp_path / "tb") == [path]
    assert list((tmp_path / "tb" / "a").iterdir()) == [path]
    assert read_back(path.parent)["eval/mnc"] == got["eval/mnc"]


def test_a_sweeps_trials_export_under_its_name(tmp_path):
    make_run(tmp_path / "tune", "t0")
    (tmp_path / "tune" / "sweep.json").write_text("{}")
    (path,) = runs.export_tensorboard([tmp_path / "tune" / "t0"], tmp_path / "tb")
    assert path.parent == tmp_path / "tb" / "tune" / "t0"
    make_run(tmp_path / "x", "a")
    make_run(tmp_path / "y", "a")
    with pytest.raises(ValueError, match="share the name 'a'"):
        runs.export_tensorboard([tmp_path / "x" / "a", tmp_path / "y" / "a"], tmp_path / "tb2")


def test_cli_export(tmp_path, capsys):
    make_run(tmp_path, "a")
    make_run(tmp_path, "b", offset=1.0)
    out = tmp_path / "tb"
    assert cli.main(["runs", "export", "a", "b", "--root", str(tmp_path), "--tensorboard", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count("wrote ") == 2 and f"tensorboard --logdir {out}" in text
    assert sorted(p.name for p in out.iterdir()) == ["a", "b"]
    assert set(read_back(out / "b")) >= {"train/loss", "eval/mnc", "eval/success_rate"}
    assert cli.main(["runs", "export", "a", "--root", str(tmp_path)]) == 2
    assert "needs --tensorboard DIR" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert cli.main(["runs", "export", "a", "--root", str(tmp_path), "--tensorboard", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err
