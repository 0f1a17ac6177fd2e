"""Bad command lines get one clear error line and exit status 2, and change nothing in a run (#12.6)."""

from __future__ import annotations

import hashlib
import json

import pytest

from pathlib import Path

from lab.cli import main

ROOT_CONFIGS = Path(__file__).resolve().parents[1] / "configs"

TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "model.max_timestep=512",
    "train.batch_size=4",
    "train.ckpt_every=4",
    "train.eval_episodes=2",
    "train.log_every=2",
    "train.threads=1",
    "relabel.w_max=0.4",
]


def _digest(run) -> dict:
    return {
        str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(run.rglob("*"))
        if p.is_file()
    }


@pytest.fixture
def maze_run(tiny_maze, tmp_path, capsys):
    assert (
        main(
            [
                "train",
                "configs/maze-small.yaml",
                f"data.path={tiny_maze.meta['path']}",
                f"run.root={tmp_path}",
                "train.steps=4",
                *TINY,
            ]
        )
        == 0
    )
    capsys.readouterr()
    return next(p for p in tmp_path.iterdir() if p.is_dir())


@pytest.mark.parametrize(
    "bad,field",
    [
        ("train.ckpt_every=0", "train.ckpt_every"),
        ("train.log_every=0", "train.log_every"),
        ("train.steps=-5", "train.steps"),
    ],
)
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


# -- every bad command line: one error line, exit status 2, no traceback, no hang, nothing written (#28.5) ----


def _files(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")}


def _bad_inputs(tmp: Path) -> None:
    """The files the bad command lines below point at."""
    (tmp / "README.md").write_text((ROOT_CONFIGS.parent / "README.md").read_text())
    (tmp / "bad.yaml").write_text("train: {steps: [1,\n")
    (tmp / "list.yaml").write_text("- 1\n- 2\n")
    (tmp / "binary.yaml").write_bytes(bytes(range(128, 256)))
    (tmp / "conf").mkdir()
    for name, meta in (
        ("meta-dir", None),
        ("meta-binary", bytes(range(128, 256))),
        ("meta-list", b"[]"),
        ("meta-torn", b'{"format": "radt-da'),
        ("meta-foreign", b'{"name": "my notes"}'),
    ):
        (tmp / name).mkdir()
        if meta is None:
            (tmp / name / "meta.json").mkdir()
        else:
            (tmp / name / "meta.json").write_bytes(meta)


BAD_LINES = [  # (arguments, a word the error line must hold); DATA is the tiny maze dataset
    (["serve", "--port", "99999"], "--port 99999"),
    (["serve", "--port", "0"], "--port 0"),
    (["serve", "--host", "999.1.1.1"], "999.1.1.1"),
    (["serve", "--host", "no.such.host.invalid"], "no.such.host.invalid"),
    (["serve", "--host", "192.0.2.1"], "cannot listen"),  # TEST-NET-1: an address of no machine here
    (["replay", "x.rrd", "--port", "70000"], "--port 70000"),
    (["train", "conf"], "is a folder"),
    (["train", "README.md"], "not valid YAML"),
    (["train", "bad.yaml"], "not valid YAML"),
    (["train", "list.yaml"], "expected a mapping"),
    (["train", "binary.yaml"], "cannot be read"),
    (["train", "missing.yaml"], "does not exist"),
    (["sweep", "README.md"], "not valid YAML"),
    (["sweep", "conf"], "sweep file"),
    (["train", "CONFIG", "data.path=meta-dir"], "meta.json"),
    (["train", "CONFIG", "data.path=meta-binary"], "meta.json"),
    (["train", "CONFIG", "data.path=meta-list"], "meta.json"),
    (["train", "CONFIG", "data.path=meta-torn"], "meta.json"),
    (["dataset", "info", "meta-dir"], "meta.json"),
    (["dataset", "info", "meta-binary"], "meta.json"),
    (["collect", "cardio", "--steps", "60", "--out", "meta-foreign", "--overwrite"], "not a radt dataset"),
    (["collect", "cardio", "--steps", "60", "--out", "conf", "--overwrite"], "not a radt dataset"),
    (["train", "CONFIG", "DATA", "train.lr=nan"], "train.lr"),
    (["train", "CONFIG", "DATA", "train.lr=inf"], "train.lr"),
    (["train", "CONFIG", "DATA", "train.grad_clip=0"], "train.grad_clip"),
    (["train", "CONFIG", "DATA", "model.embed_dim=0"], "model.embed_dim"),
    (["train", "CONFIG", "DATA", "model.n_layer=0"], "model.n_layer"),
    (["train", "CONFIG", "DATA", "model.dropout=1.5"], "model.dropout"),
    (["train", "CONFIG", "DATA", "train.seed=-1"], "train.seed"),
    (["train", "CONFIG", "DATA", "train.device=gpu"], "train.device"),
    (["train", "CONFIG", "DATA", "env.n_avoid=0"], "env.n_avoid"),
    (["train", "CONFIG", "DATA", "data.steps=0"], "data.steps"),
    (["train", "CONFIG", "DATA", "run.name=../x"], "run.name"),
    (["train", "CONFIG", "DATA", "run.name=a/b"], "run.name"),
    (["train", "CONFIG", "DATA", "run.name=.."], "run.name"),
    (["train", "--resume", "conf"], "not a run directory"),
    (["train", "--resume", "README.md"], "not a run directory"),
    (["eval", "README.md"], "README.md"),
    (["eval", "missing-run"], "missing-run"),
    (["eval", "missing-run", "--starts", "0101"], "15 0/1 genes"),
    (["eval", "missing-run", "--action-gain", "0"], "--action-gain: model.action_gain: 0.0"),
    (["eval", "missing-run", "--z-guidance", "-1"], "--z-guidance: model.z_guidance: -1.0"),
    (["dataset", "stitch", "missing-data", "--out", "stitched"], "missing-data"),
]


@pytest.mark.parametrize("argv,says", BAD_LINES, ids=[" ".join(a) for a, _ in BAD_LINES])
def test_every_bad_command_line_is_one_error_line_and_writes_nothing(
    argv, says, tiny_maze, tmp_path, capsys, monkeypatch
):
    import threading

    monkeypatch.chdir(tmp_path)
    _bad_inputs(tmp_path)
    root = tmp_path / "runs"
    argv = [
        str(ROOT_CONFIGS / "maze-small.yaml")
        if a == "CONFIG"
        else f"data.path={tiny_maze.meta['path']}"
        if a == "DATA"
        else a
        for a in argv
    ]
    if argv[0] == "train" and argv[1] != "--resume":  # the case's own settings last: they win
        argv = argv[:2] + [f"run.root={root}", *TINY] + argv[2:]
    before = _files(tmp_path)
    rc = []
    t = threading.Thread(target=lambda: rc.append(main(argv)), daemon=True)  # serve/replay hung here before
    t.start()
    t.join(120)
    assert not t.is_alive(), f"{argv} still running after 120 s"
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == [2] and len(err) == 1 and err[0].startswith("error: ") and says in err[0], (rc, err)
    assert _files(tmp_path) == before  # no run folder, no partial dataset, nothing


def test_a_cuda_device_on_a_machine_without_one_is_refused_before_a_run_exists(tiny_maze, tmp_path, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    rc = main(
        [
            "train",
            "configs/maze-small.yaml",
            f"data.path={tiny_maze.meta['path']}",
            f"run.root={tmp_path}",
            "train.device=cuda",
            *TINY,
        ]
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "train.device=cuda" in err[0], err
    assert not any(tmp_path.iterdir())
