"""`radt-lab table fetch-widths|maze-counts` (radt/tables.py): the paper's Tables 1-2 beside ours, from
baseline run folders made here in the layout radt/runs/rundir.py lists and radt/baselines/common.py writes."""

from __future__ import annotations

import json
import os
import re
import socket
import time
from pathlib import Path

import pytest
import yaml

from lab.cli import main
from radt import runs, tables
from radt.envs import entry
from radt.io import write_json
from run_factory import make_run

FETCH_PAPER = entry("fetch").paper_table.results
MAZE_PAPER = entry("maze").paper_table.results

PAPER_TEX = Path(__file__).resolve().parents[2] / "shared" / "paper" / "radt-paper.tex"


def baseline_run(
    root,
    name,
    *,
    algo="amlag",
    env="maze",
    setting=3,
    seed=0,
    state="finished",
    evals=None,
    chosen_step=None,
    eval_files=None,
    pid=None,
    impassable=False,
    section=None,
    trained=tables.PROTOCOL.steps,
    episodes=tables.PROTOCOL.episodes,
) -> Path:
    """A baseline run as common.train_run leaves it: config.yaml (algo, env, train.seed), run.json,
    metrics.jsonl with eval lines {step: (mnc, sr)} over `episodes` episodes, chosen.json, status.json
    (`trained` updates: the table's protocol by default), and eval/<stem>.json as common.evaluate_run
    writes them: eval_files = {stem: (checkpoint name, step, mnc, sr, seeds)}."""
    evals = evals if evals is not None else {1000: (0.05, 0.5), 2000: (0.04, 0.6)}
    key = "n_avoid" if env == "maze" else "box_width"
    cfg = {
        "algo": algo,
        "env": {"name": env, "n_avoid": 1, "box_width": 0.16, key: setting, "impassable": impassable},
        "data": {"path": f"data/{env}", "obstacle_seed": 0},
        "train": {"steps": trained, "seed": seed, "eval_episodes": episodes},
        "run": {"root": str(root), "name": name, "preset": f"{algo}-{env}"},
        algo: section or {},
    }
    run = runs.create(root, cfg, yaml.safe_dump(cfg), name)
    log = runs.MetricsLog(run / "metrics.jsonl")
    log.write({"kind": "info", "step": 0, "algo": algo})
    lines = []
    for step, (mnc, sr) in evals.items():
        log.write({"kind": "train", "step": step, "loss": 1.0})
        rec = {
            "kind": "eval",
            "step": step,
            "checkpoint": f"checkpoints/step-{step:06d}.pt",
            "mnc": mnc,
            "success_rate": sr,
            "setting": {key: setting},
            "episodes": episodes,
        }
        log.write(rec)
        lines.append(rec)
    chosen = next(e for e in lines if e["step"] == chosen_step) if chosen_step else runs.select_checkpoint(lines)
    if chosen is not None:
        write_json(run / "chosen.json", chosen)
    write_json(
        run / "status.json",
        {
            "state": state,
            "pid": pid or 1,
            "host": socket.gethostname(),
            "heartbeat": time.time(),
            "step": trained,
            "chosen": chosen,
        },
    )
    for stem, (ckpt, step, mnc, sr, seeds) in (eval_files or {}).items():
        write_json(
            run / "eval" / f"{stem}.json",
            {
                "settings": [
                    {
                        "setting": {key: setting},
                        "mnc": mnc,
                        "mnc_std": 0.001,
                        "success_rate": sr,
                        "success_rate_std": 0.01,
                        "per_seed": [],
                    }
                ],
                "env": env,
                "suite": stem.split("-", 1)[0],
                "prompt": "task",
                "episodes": episodes,
                "seeds": seeds,
                "algo": algo,
                "checkpoint": str(run / ckpt),
                "step": step,
            },
        )
    return run


def radt_eval(path, env="maze", table=None) -> Path:
    """A `radt-lab eval --suite default` result: {setting: (mnc, mnc_std, sr, sr_std)}."""
    key = "n_avoid" if env == "maze" else "box_width"
    table = table or {1: (0.012, 0.002, 0.9, 0.01)}
    write_json(
        path,
        {
            "settings": [
                {"setting": {key: v}, "mnc": m, "mnc_std": ms, "success_rate": s, "success_rate_std": ss}
                for v, (m, ms, s, ss) in table.items()
            ],
            "env": env,
            "suite": "default",
            "prompt": "task",
            "episodes": 60,
            "seeds": [0, 1, 2],
            "checkpoint": "elsewhere/model.pt",
            "step": 100,
        },
    )
    return Path(path)


def cells_of(md: str, label: str) -> list[str]:
    """The cells of the markdown row whose first cell is `label` (setting, then 4 per method)."""
    for ln in md.splitlines():
        parts = [c.strip() for c in ln.strip().strip("|").split("|")]
        if parts and parts[0] == label:
            return parts
    raise AssertionError(f"no row {label!r} in\n{md}")


def col(method: str, which: str) -> int:
    """Column index of a method's `ours MNC`, `ours SR`, `paper MNC` or `paper SR`."""
    return 1 + 4 * tables.METHODS.index(method) + ("ours MNC", "ours SR", "paper MNC", "paper SR").index(which)


# -- the paper's numbers ---------------------------------------------------------------------------


def _tex_rows(label: str) -> dict[str, list[tuple[float, float]]]:
    text = PAPER_TEX.read_text()
    body = text.split(rf"\label{{{label}}}", 1)[1].split(r"\bottomrule", 1)[0]
    rows = {}
    for ln in body.splitlines():
        cells = ln.split("&")
        if len(cells) != 9 or not re.match(r"\s*[\d.]+\s*$", cells[0]):
            continue
        pairs = [re.search(r"([\d.]+)\s*\}?\s*\{\\scriptscriptstyle\s*\\pm\s*([\d.]+)", c) for c in cells[1:]]
        rows[cells[0].strip()] = [(float(m.group(1)), float(m.group(2))) for m in pairs]
    return rows


@pytest.mark.skipif(not PAPER_TEX.exists(), reason="the paper's source is not next to this checkout")
@pytest.mark.parametrize("label,paper", [("tab:table1", FETCH_PAPER), ("tab:table2", MAZE_PAPER)])
def test_transcription_matches_the_paper_source(label, paper):
    rows = _tex_rows(label)
    assert len(rows) == len(paper["radt"])
    for setting, pairs in rows.items():
        key = float(setting) if label == "tab:table1" else int(setting)
        for i, m in enumerate(tables.METHODS):
            mnc, sr = pairs[2 * i], pairs[2 * i + 1]
            assert paper[m][key] == (*mnc, *sr), (label, setting, m)


def test_paper_columns_are_the_transcribed_numbers(tmp_path):
    for name, paper in (("fetch-widths", FETCH_PAPER), ("maze-counts", MAZE_PAPER)):
        t = tables.build(name, runs_root=tmp_path / "none")
        md = tables.markdown(t)
        assert [r["setting"] for r in t["rows"]] == sorted(paper["radt"])
        for row in t["rows"]:
            label = cells_of(md, tables._row_label(tables.kind_of(name), row))
            for m in tables.METHODS:
                mnc, mnc_std, sr, sr_std = paper[m][row["setting"]]
                assert row["cells"][m]["paper"] == {
                    "mnc": mnc,
                    "mnc_std": mnc_std,
                    "success_rate": sr,
                    "success_rate_std": sr_std,
                }
                assert label[col(m, "paper MNC")] == f"{mnc} ± {mnc_std}"
                assert label[col(m, "paper SR")] == f"{sr} ± {sr_std}"
    # the docs script prints the same RADT numbers: one transcription
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "mrt", Path(__file__).resolve().parents[1] / "docs" / "make_reproduction_tables.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.PAPER_FETCH is FETCH_PAPER["radt"] and mod.PAPER_MAZE is MAZE_PAPER["radt"]


# -- ours: the baselines ---------------------------------------------------------------------------


def test_two_training_seeds_give_mean_std_and_n(tmp_path):
    baseline_run(tmp_path, "amlag-3-s0", seed=0, evals={1000: (0.04, 0.6)})
    baseline_run(tmp_path, "amlag-3-s1", seed=1, evals={1000: (0.06, 0.8)})
    t = tables.build("maze-counts", runs_root=tmp_path, radt=radt_eval(tmp_path / "r.json"))
    cell = next(r for r in t["rows"] if r["setting"] == 3)["cells"]["amlag"]["ours"]
    assert cell["n"] == 2 and sorted(cell["runs"]) == ["amlag-3-s0", "amlag-3-s1"]
    assert cell["mnc"] == pytest.approx(5.0) and cell["mnc_std"] == pytest.approx(1.0)  # x100: MNC in 1e-2
    assert cell["success_rate"] == pytest.approx(0.7) and cell["success_rate_std"] == pytest.approx(0.1)
    md = tables.markdown(t)
    row = cells_of(md, "3")  # RADT measured 1 region only here: no zero-shot cell of ours
    assert row[col("amlag", "ours MNC")] == "5.000 ± 1.000 (n=2 of 3)"
    assert row[col("amlag", "ours SR")] == "0.700 ± 0.100"
    assert "AM-Lag, n_avoid 3 (n=2): amlag-3-s0 (train seed 0" in md and "amlag-3-s1 (train seed 1" in md
    # the other settings and algorithms measured nothing
    assert row[col("wgcsl", "ours MNC")] == "-" and cells_of(md, "1")[col("amlag", "ours MNC")] == "-"


def test_a_repeated_training_seed_is_said(tmp_path):
    baseline_run(tmp_path, "a", seed=0)
    baseline_run(tmp_path, "b", seed=0)
    t = tables.build("maze-counts", runs_root=tmp_path)
    assert "training seed(s) 0 repeated" in tables.markdown(t)


def test_an_eval_file_of_the_chosen_checkpoint_is_preferred(tmp_path):
    baseline_run(
        tmp_path,
        "wg",
        algo="wgcsl",
        evals={1000: (0.05, 0.5), 2000: (0.08, 0.3)},
        eval_files={
            "trained-model": ("model.pt", 1000, 0.02, 0.9, [0, 1, 2]),
            # another checkpoint's evaluation (not the chosen step 1000) does not count
            "trained-step-002000": ("checkpoints/step-002000.pt", 2000, 0.5, 0.1, [0, 1, 2, 3]),
        },
    )
    used = tables.baseline_runs(tables.kind_of("maze-counts"), tmp_path)["used"]
    assert len(used) == 1 and used[0]["source"] == "eval/trained-model.json"
    assert (used[0]["mnc"], used[0]["success_rate"], used[0]["seeds"]) == (0.02, 0.9, [0, 1, 2])
    # without it: the chosen step's training-time eval line, evaluation seed 0
    (tmp_path / "wg" / "eval" / "trained-model.json").unlink()
    used = tables.baseline_runs(tables.kind_of("maze-counts"), tmp_path)["used"]
    assert (used[0]["mnc"], used[0]["success_rate"], used[0]["seeds"]) == (0.05, 0.5, [0])
    assert used[0]["source"] == "metrics.jsonl eval line, step 1000"


def test_unfinished_and_foreign_runs_are_skipped_and_reported(tmp_path):
    baseline_run(tmp_path, "done", setting=4)
    baseline_run(tmp_path, "still-training", setting=4, state="running", pid=os.getpid())
    baseline_run(tmp_path, "died", setting=4, state="crashed")
    baseline_run(tmp_path, "fetch-one", env="fetch", setting=0.16)
    baseline_run(tmp_path, "odd", algo="ppo", setting=4)
    baseline_run(tmp_path, "solid", setting=4, impassable=True)  # Cao's setting: not the paper's tables
    baseline_run(tmp_path, "amlag-bc", setting=4, section={"bc_weight": 1.0})  # our variant, not AM-Lag
    make_run(tmp_path, "a-radt-run")  # RADT's own run folder: not a baseline
    t = tables.build("maze-counts", runs_root=tmp_path, radt=radt_eval(tmp_path / "r.json"))
    assert [u["run"] for u in t["runs"]["used"]] == ["done"]
    reasons = {s["run"]: s["reason"] for s in t["runs"]["skipped"]}
    assert reasons["still-training"] == "not finished (state: running)"
    assert reasons["died"] == "not finished (state: crashed)"
    assert (
        "not one of amlag, rbsl, wgcsl" in reasons["odd"]
        and "impassable" in reasons["solid"]
        and "variant" in reasons["amlag-bc"]
    )
    assert len(reasons) == 5
    assert {o["run"] for o in t["runs"]["other"]} == {"fetch-one", "a-radt-run"}
    md = tables.markdown(t)
    assert "- still-training (amlag, n_avoid 4): not finished (state: running)" in md
    assert "a-radt-run (RADT run: config.yaml has no algo)" in md
    assert cells_of(md, "4 (zero-shot: paper)")[col("amlag", "ours MNC")].endswith("(n=1 of 3)")


def test_a_smoke_run_short_of_the_protocol_is_skipped_with_its_reason(tmp_path):
    # the 400-step, 10-episode smoke test that once stood as Table 2's WGCSL cell
    baseline_run(tmp_path, "smoke", algo="wgcsl", setting=1, trained=400, episodes=10, evals={400: (0.045, 0.4)})
    baseline_run(tmp_path, "few-episodes", algo="wgcsl", setting=1, episodes=10, evals={400: (0.045, 0.4)})
    baseline_run(
        tmp_path,
        "quick-eval",
        algo="wgcsl",
        setting=3,
        episodes=10,
        evals={400: (0.045, 0.4)},
        eval_files={"trained-model": ("model.pt", 400, 0.03, 0.5, [0, 1, 2])},
    )  # also 10 episodes
    baseline_run(tmp_path, "full", algo="wgcsl", setting=4)
    t = tables.build("maze-counts", runs_root=tmp_path)
    assert [u["run"] for u in t["runs"]["used"]] == ["full"]
    reasons = {s["run"]: s["reason"] for s in t["runs"]["skipped"]}
    assert reasons["smoke"] == "trained 400 updates; the table's protocol is >= 20,000"
    assert reasons["few-episodes"] == (
        "its number is over 10 evaluation episodes (metrics.jsonl eval line, step 400); the table's protocol is >= 60"
    )
    assert "over 10 evaluation episodes" in reasons["quick-eval"]
    md = tables.markdown(t)
    assert cells_of(md, "1")[col("wgcsl", "ours MNC")] == "-"  # the smoke run is no cell
    assert (
        "Protocol: a baseline run counts when it trained >= 20,000 updates and its number is over >= 60 "
        "evaluation episodes; the paper's cells are over 3 training seeds"
    ) in md
    assert "- smoke (wgcsl, n_avoid 1): trained 400 updates; the table's protocol is >= 20,000" in md
    # a table under another protocol says so and counts by it
    small = tables.build("maze-counts", runs_root=tmp_path, protocol=tables.Protocol(steps=400, episodes=10, seeds=1))
    assert {u["run"] for u in small["runs"]["used"]} == {"smoke", "few-episodes", "quick-eval", "full"}
    assert ">= 400 updates" in tables.markdown(small)


def test_rbsl_counts_and_widths_match_within_a_tolerance(tmp_path):
    baseline_run(
        tmp_path,
        "rb",
        algo="rbsl",
        env="fetch",
        setting=0.18000001,
        evals={1000: (0.3, 1.0)},
        eval_files={"trained-model": ("model.pt", 1000, 0.25, 0.95, [0, 1])},
    )
    t = tables.build(
        "fetch-widths",
        runs_root=tmp_path,
        radt=radt_eval(
            tmp_path / "r.json", env="fetch", table={0.16: (0.04, 0.01, 1.0, 0.0), 0.18000001: (0.05, 0.01, 0.98, 0.01)}
        ),
    )
    assert [r["setting"] for r in t["rows"]] == [0.16, 0.18, 0.20, 0.22, 0.24]  # no 0.18000001 row
    row = cells_of(tables.markdown(t), "0.18 (zero-shot)")  # RADT measured it past its w_max 0.16
    assert (
        row[col("rbsl", "ours MNC")] == "0.250 (n=1 of 3)" and row[col("rbsl", "ours SR")] == "0.950"
    )  # one run: no ±
    assert row[col("radt", "ours MNC")] == "0.050 ± 0.010" and row[col("rbsl", "paper MNC")] == "0.484 ± 0.016"
    assert cells_of(tables.markdown(t), "0.20 (zero-shot: paper)")[col("radt", "ours MNC")] == "-"


def test_a_setting_the_paper_lacks_gets_its_own_row(tmp_path):
    baseline_run(tmp_path, "two", setting=2)
    t = tables.build("maze-counts", runs_root=tmp_path)
    assert [r["setting"] for r in t["rows"]] == [1, 2, 3, 4, 5, 6, 7]
    row = cells_of(tables.markdown(t), "2")
    assert row[col("amlag", "paper MNC")] == "-" and row[col("amlag", "ours MNC")] != "-"


# -- ours: RADT --------------------------------------------------------------------------------------


def test_radt_from_a_run_marks_zero_shot_by_its_training_config(tmp_path):
    # relabel.n_avoid_max is 1 in this run's config: 3 regions are zero-shot for ours, not the paper's
    run = make_run(tmp_path, "radt-run", suites={"default-model": {1: (0.01, 0.8), 3: (0.03, 0.7), 9: (0.1, 0.6)}})
    t = tables.build("maze-counts", runs_root=tmp_path, radt="radt-run")  # a run name under --runs
    assert t["radt"]["source"] == str(run / "eval" / "default-model.json")
    assert t["radt"]["trained_max"] == 1 and t["radt"]["trained_from"] == str(run / "config.yaml")
    labels = [tables._row_label(tables.kind_of("maze-counts"), r) for r in t["rows"]]
    assert labels == [
        "1",
        "3 (zero-shot: ours)",
        "4 (zero-shot: paper)",
        "5 (zero-shot: paper)",
        "6 (zero-shot: paper)",
        "7 (zero-shot: paper)",
    ]
    md = tables.markdown(t)
    assert cells_of(md, "3 (zero-shot: ours)")[col("radt", "ours MNC")] == "3.000 ± 0.000"
    assert "also evaluated at n_avoid 9" in md


def test_radt_that_is_not_a_default_suite_of_this_env_is_refused(tmp_path):
    with pytest.raises(ValueError, match="needs a fetch evaluation"):
        tables.build("fetch-widths", runs_root=tmp_path, radt=radt_eval(tmp_path / "maze.json"))
    with pytest.raises(FileNotFoundError, match="no such evaluation JSON"):
        tables.build("maze-counts", runs_root=tmp_path, radt=tmp_path / "missing.json")
    run = make_run(tmp_path, "no-eval")
    with pytest.raises(FileNotFoundError, match="radt-lab eval .* --suite default"):
        tables.build("maze-counts", runs_root=tmp_path, radt=run)


# -- the command ----------------------------------------------------------------------------------


def test_cli_writes_table_json_and_plot(tmp_path, capsys):
    root = tmp_path / "runs"
    baseline_run(root, "am-s0", seed=0, setting=1, evals={1000: (0.02, 0.9)})
    baseline_run(root, "am-s1", seed=1, setting=1, evals={1000: (0.04, 0.7)})
    r = radt_eval(tmp_path / "radt.json", table={1: (0.012, 0.002, 0.9, 0.01), 3: (0.03, 0.01, 0.8, 0.02)})
    png, js, md = tmp_path / "out" / "t.png", tmp_path / "out" / "t.json", tmp_path / "out" / "t.md"
    rc = main(
        [
            "table",
            "maze-counts",
            "--runs",
            str(root),
            "--radt",
            str(r),
            "--plot",
            str(png),
            "--json",
            str(js),
            "--out",
            str(md),
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert md.read_text() == cap.out
    row = cells_of(cap.out, "1")
    assert (
        row[col("amlag", "ours MNC")] == "3.000 ± 1.000 (n=2 of 3)" and row[col("radt", "ours MNC")] == "1.200 ± 0.200"
    )
    data = json.loads(js.read_text())
    assert data["kind"] == "maze-counts" and data["mnc_scale"] == 100
    assert data["rows"][0]["cells"]["amlag"]["ours"]["n"] == 2
    assert data["rows"][0]["cells"]["wgcsl"]["paper"]["mnc"] == 3.117
    assert f"wrote {png}" in cap.err


@pytest.mark.parametrize(
    "argv,says",
    [
        (["table", "widths"], "expected one of fetch-widths, maze-counts"),
        (["table", "maze-counts", "--radt", "nowhere.json"], "nowhere.json"),
        (["table", "maze-counts", "--radt", "no-such-run"], "no-such-run"),
    ],
)
def test_cli_errors_are_one_line(tmp_path, capsys, argv, says):
    assert main(argv + ["--runs", str(tmp_path), "--plot", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and says in err[0]
    assert not (tmp_path / "p.png").exists()
