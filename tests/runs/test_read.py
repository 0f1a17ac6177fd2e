"""Reading run folders (radt.runs): runs tables, comparisons and plots over run directories made by hand (plus one
real short training, marked slow)."""

import json
import os
import struct

import numpy as np
import pytest

from radt import runs
from radt.config import load
from run_factory import make_run as _make_run


def make_run(
    root,
    name,
    overrides=(),
    state="finished",
    pid=None,
    steps=(10, 20),
    total=20,
    wall=12.5,
    evals=None,
    suites=None,
    **kw,
):
    """A maze run with placeholder checkpoints (radt.runs never reads them)."""
    return _make_run(
        root,
        name,
        overrides=overrides,
        state=state,
        pid=pid,
        steps=steps,
        total=total,
        wall=wall,
        evals=evals,
        suites=suites,
        **kw,
    )


def test_list_runs_tells_running_finished_crashed(three_states):
    rows = {r["name"]: r for r in runs.list_runs(three_states)}
    assert {n: r["state"] for n, r in rows.items()} == {
        "a-finished": "finished",
        "b-running": "running",
        "c-crashed": "crashed",
    }
    fin, crashed = rows["a-finished"], rows["c-crashed"]
    assert (fin["step"], fin["total_steps"], fin["wall_time"]) == (20, 20, 12.5)
    # the selection rule picked step 20 (SR within 0.05 of the best, lower MNC)
    assert (fin["chosen_step"], fin["mnc"], fin["success_rate"]) == (20, 0.03, 0.52)
    assert fin["env"] == "maze" and fin["seed"] == 0 and fin["created"]
    # a crashed run has no stored wall time: its last train line's is the time it got to
    assert crashed["step"] == 15 and crashed["wall_time"] == pytest.approx(12.5 * 15 / 20)
    assert crashed["chosen_step"] == 10


def test_list_runs_skips_non_runs_and_filters_env(tmp_path):
    make_run(tmp_path, "m1")
    make_run(tmp_path, "f1", overrides=["env.name=fetch"])
    (tmp_path / "not-a-run").mkdir()
    (tmp_path / "stray.txt").write_text("x")
    assert sorted(r["name"] for r in runs.list_runs(tmp_path)) == ["f1", "m1"]
    assert [r["name"] for r in runs.list_runs(tmp_path, env="fetch")] == ["f1"]
    with pytest.raises(ValueError, match="'lunar'.*expected one of fetch"):
        runs.list_runs(tmp_path, env="lunar")
    with pytest.raises(FileNotFoundError, match="no such runs root"):
        runs.list_runs(tmp_path / "nowhere")


def test_sort_by_any_column_missing_values_last(tmp_path):
    make_run(tmp_path, "low", evals={10: (0.1, 0.2)}, steps=(10,))
    make_run(tmp_path, "high", evals={10: (0.1, 0.9)}, steps=(10,))
    make_run(tmp_path, "none", evals={}, steps=(10,))
    rows = runs.list_runs(tmp_path)
    assert [r["name"] for r in runs.sort_runs(rows, "sr")] == ["low", "high", "none"]
    assert [r["name"] for r in runs.sort_runs(rows, "success_rate", descending=True)] == ["high", "low", "none"]
    assert [r["name"] for r in runs.sort_runs(rows, "name")] == ["high", "low", "none"]
    with pytest.raises(ValueError, match="--sort 'speed'.*expected one of"):
        runs.sort_runs(rows, "speed")


def test_compare_shows_exactly_the_differing_keys(tmp_path):
    a = make_run(tmp_path, "a", overrides=["model.adelta=1.0", "train.seed=0"])
    b = make_run(tmp_path, "b", overrides=["model.adelta=2.0", "train.seed=1", "relabel.sampler=contour"])
    c = runs.compare([a, b])
    assert c["differing"] == {
        "model.adelta": [1.0, 2.0],
        "relabel.sampler": ["uniform", "contour"],
        "train.seed": [0, 1],
    }
    # two experiments (adelta, sampler), one seed each: nothing to average
    assert [g["runs"] for g in c["groups"]] == [[0], [1]]
    assert c["chosen"]["groups"] == [None, None]
    with pytest.raises(ValueError, match="at least two runs"):
        runs.compare([a])


def test_compare_identical_configs_differ_in_nothing(tmp_path):
    a, b = make_run(tmp_path, "a"), make_run(tmp_path, "b")
    assert runs.compare([a, b])["differing"] == {}


def test_compare_older_schema_at_defaults_unknown_keys_as_none(tmp_path):
    from omegaconf import OmegaConf

    old, new = make_run(tmp_path, "old"), make_run(tmp_path, "new")
    cfg = OmegaConf.to_container(OmegaConf.load(old / "config.yaml"))
    del cfg["model"]["max_timestep"]  # made before the key existed: its default is what it ran with
    cfg["model"]["future_knob"] = 3  # a key this code does not know
    (old / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    c = runs.compare([old, new])
    assert c["differing"] == {"model.future_knob": [3, None]}
    assert c["filled_from_defaults"] == {"model.max_timestep": [0], "model.future_knob": [1]}


def test_compare_eval_tables_mean_std_over_seeds(tmp_path):
    mnc = {0: (0.02, 0.04), 1: (0.04, 0.08), 2: (0.06, 0.09)}  # seed: (n_avoid=1 MNC, n_avoid=3 MNC)
    paths = []
    for seed, (m1, m3) in mnc.items():
        suites = {
            "default-model": {1: (m1, 0.5 + 0.1 * seed), 3: (m3, 0.4)},
            # an older checkpoint's result: the chosen model's must win
            "default-step-000010": {1: (9.0, 0.0), 3: (9.0, 0.0)},
        }
        paths.append(make_run(tmp_path, f"s{seed}", overrides=[f"train.seed={seed}"], suites=suites))
    c = runs.compare(paths)
    assert list(c["differing"]) == ["train.seed"]
    assert [g["runs"] for g in c["groups"]] == [[0, 1, 2]]
    table = c["eval"]["default/task"]
    assert table["setting"] == "n_avoid" and [r["setting"] for r in table["rows"]] == [1, 3]
    row1 = table["rows"][0]
    assert [cell["mnc"] for cell in row1["runs"]] == [0.02, 0.04, 0.06]
    g = row1["groups"][0]
    assert g["n"] == 3
    assert g["mnc"] == pytest.approx(0.04) and g["mnc_std"] == pytest.approx(np.std([0.02, 0.04, 0.06]))
    assert g["success_rate"] == pytest.approx(0.6) and g["success_rate_std"] == pytest.approx(np.std([0.5, 0.6, 0.7]))
    assert c["chosen"]["groups"][0]["mnc"] == pytest.approx(0.03)  # every run chose step 20 (MNC 0.03)


def test_compare_names_the_task_result_and_each_ablation_by_suite_and_prompt(tmp_path):
    # the ablation's file sorts before the task's (in_dist-model-no-avoid < in_dist-model.): it once
    # stood in for the task result under "suite in_dist"
    suites = {
        "in_dist-model": {1: (0.261, 0.7)},
        "in_dist-model-no-avoid": {1: (0.185, 0.8)},
        "in_dist-model-z0": {1: (0.3, 0.6)},
    }
    a, b = (make_run(tmp_path, n, overrides=[f"train.seed={i}"], suites=suites) for i, n in enumerate("ab"))
    c = runs.compare([a, b])
    assert list(c["eval"]) == ["in_dist/task", "in_dist/no-avoid", "in_dist/z0"]
    task, no_avoid = c["eval"]["in_dist/task"], c["eval"]["in_dist/no-avoid"]
    assert (task["suite"], task["prompt"]) == ("in_dist", "task") and task["label"] == "suite in_dist, prompt task"
    assert no_avoid["label"] == "suite in_dist, prompt no-avoid (ablation)"
    assert task["rows"][0]["runs"][0]["mnc"] == 0.261 and no_avoid["rows"][0]["runs"][0]["mnc"] == 0.185
    assert all(f.endswith("in_dist-model.json") for f in task["files"])
    # one evaluation seed: n = 1 and no std (a std over one seed is 0 by construction)
    assert task["rows"][0]["runs"][0] == {"mnc": 0.261, "success_rate": 0.7, "n": 1}
    assert runs.eval_results(a)[("in_dist", "no-avoid")]["file"].endswith("in_dist-model-no-avoid.json")


def test_one_rule_says_which_evaluation_stands_for_a_run(tmp_path):
    """RunDir.evaluations, which runs compare and the paper tables both read: per suite and prompt, the
    chosen model's result (model.pt, or the chosen checkpoint at the chosen step) over the most seeds, else
    the latest checkpoint's."""
    run = make_run(
        tmp_path, "a", suites={"in_dist-step-000010": {1: (0.5, 0.1)}, "in_dist-step-000020": {1: (0.4, 0.2)}}
    )
    rd = runs.RunDir(run)
    # nothing of the chosen model (step 20 is chosen, but its file says step 20 only through the factory's
    # `step`: make both name their own step) -> the latest checkpoint's
    for stem, step in (("in_dist-step-000010", 10), ("in_dist-step-000020", 20)):
        f = rd.eval_dir / f"{stem}.json"
        f.write_text(f.read_text().replace('"step": 20', f'"step": {step}'))
    rd.chosen.write_text('{"step": 10, "checkpoint": "checkpoints/step-000010.pt", "mnc": 0.05, "success_rate": 0.5}')
    (res,) = rd.evaluations().values()
    assert res["file"].endswith("in_dist-step-000010.json") and res["chosen"]  # the chosen one beats a later one
    rd.chosen.write_text('{"step": 5, "checkpoint": "checkpoints/step-000005.pt"}')
    (res,) = rd.evaluations().values()
    assert res["file"].endswith("in_dist-step-000020.json") and not res["chosen"]  # else the latest
    # model.pt at the chosen step, evaluated twice: the one over more seeds stands, whichever is newer
    rd.chosen.write_text('{"step": 20, "checkpoint": "checkpoints/step-000020.pt"}')
    make_run(tmp_path, "b", suites={"in_dist-model": {1: (0.3, 0.6)}}, eval_seeds=(0, 1, 2))
    make_run(tmp_path, "c", suites={"in_dist-model": {1: (0.9, 0.1)}})
    for name, stem in (("b", "in_dist-model-3seeds"), ("c", "in_dist-model")):
        src = tmp_path / name / "eval" / "in_dist-model.json"
        (rd.eval_dir / f"{stem}.json").write_text(src.read_text().replace(str(tmp_path / name), str(run)))
    (res,) = rd.evaluations().values()
    assert res["file"].endswith("in_dist-model-3seeds.json") and res["seeds"] == [0, 1, 2]


def test_compare_cells_over_several_evaluation_seeds_keep_their_std(tmp_path):
    a, b = (make_run(tmp_path, n, suites={"default-model": {1: (0.02, 0.5)}}, eval_seeds=(0, 1, 2)) for n in "ab")
    cell = runs.compare([a, b])["eval"]["default/task"]["rows"][0]["runs"][0]
    assert cell == {"mnc": 0.02, "mnc_std": 0.0, "success_rate": 0.5, "success_rate_std": 0.0, "n": 3}


def test_curves_carry_the_system_figures_a_train_line_logs(tmp_path):
    run = make_run(tmp_path, "sys")
    lines = list(runs.iter_metrics(run / "metrics.jsonl"))
    figures = runs.system_figures("cpu")
    assert figures["rss_mb"] > 10 and "gpu_mem_mb" not in figures  # a CPU run has no GPU memory
    # CPU time in this window, until the process's own clock (ticks of 10 ms) has moved: a fixed amount
    # of work could be counted as no tick on a loaded machine
    t0 = sum(os.times()[:2])
    while sum(os.times()[:2]) - t0 < 0.03:
        sum(i * i for i in range(20_000))
    busy = runs.system_figures("cpu")
    assert 0 < busy["cpu_percent"] < 100 * 64
    lines[1].update(figures)
    (run / "metrics.jsonl").write_text("".join(json.dumps(x) + "\n" for x in lines))
    c = runs.curves(run)
    assert c["train"]["rss_mb"][0] == pytest.approx(figures["rss_mb"]) and np.isnan(c["train"]["rss_mb"][1])


def test_compare_refuses_runs_of_different_envs(tmp_path):
    a = make_run(tmp_path, "a")
    b = make_run(tmp_path, "b", overrides=["env.name=fetch"])
    with pytest.raises(ValueError, match="different environments"):
        runs.compare([a, b])


def test_curves_arrays_dedup_and_nan(tmp_path):
    run = make_run(tmp_path, "r", steps=(10, 20))
    # a resumed run's redone step keeps its newest line; a missing value is NaN; a cut line is skipped
    with open(run / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"kind": "train", "step": 20, "loss": 7.0}) + "\n")
        f.write('{"kind": "train", "step": 3')
    c = runs.curves(run)
    assert c["train"]["step"].tolist() == [10, 20]
    assert c["train"]["loss"].tolist() == [0.1, 7.0]
    assert np.isnan(c["train"]["lr"][1])
    assert c["eval"]["step"].tolist() == [10, 20] and c["eval"]["mnc"].tolist() == [0.05, 0.03]
    assert c["chosen_step"] == 20


def test_smooth_ema_is_debiased():
    y = np.array([2.0, 2.0, np.nan, 2.0])
    assert np.allclose(runs.smooth_ema(y, 0.9)[[0, 1, 3]], 2.0)  # no pull towards 0 at the start
    assert np.array_equal(runs.smooth_ema(np.array([1.0, 5.0]), 0.0), [1.0, 5.0])
    with pytest.raises(ValueError, match="smoothing weight 1.0"):
        runs.smooth_ema(y, 1.0)


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG file"
    return struct.unpack(">II", data[16:24])  # IHDR width, height


def test_plot_writes_a_png_of_the_asked_size(three_states, tmp_path):
    out = tmp_path / "out" / "cmp.png"
    paths = [three_states / n for n in ("a-finished", "b-running", "c-crashed")]
    assert runs.plot(paths, out, dpi=50) == out
    assert out.stat().st_size > 0
    assert png_size(out) == (13 * 50, int(6.8 * 50))
    with pytest.raises(ValueError, match="expected a .png"):
        runs.plot(paths, tmp_path / "cmp.pdf")


def test_run_labels_name_the_differing_values(tmp_path):
    a = make_run(tmp_path, "a", overrides=["model.adelta=1.0", "train.seed=0", "relabel.seed=5"])
    b = make_run(tmp_path, "b", overrides=["model.adelta=2.0", "train.seed=1", "relabel.seed=6"])
    assert runs.run_labels([a, b]) == [
        "adelta=1.0 relabel.seed=5 train.seed=0",
        "adelta=2.0 relabel.seed=6 train.seed=1",
    ]


def test_resolve_run_by_path_name_and_prefix(tmp_path):
    r = make_run(tmp_path, "maze-s0-aaa")
    make_run(tmp_path, "maze-s1-bbb")
    assert runs.resolve_run(r) == r
    assert runs.resolve_run("maze-s0-aaa", tmp_path) == r
    assert runs.resolve_run("maze-s0", tmp_path) == r
    with pytest.raises(ValueError, match="ambiguous.*maze-s0-aaa, maze-s1-bbb"):
        runs.resolve_run("maze-s", tmp_path)
    with pytest.raises(ValueError, match="'nope': not a run directory"):
        runs.resolve_run("nope", tmp_path)


# -- one real short training --------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    from radt.data.collect import collect
    from radt.cli.evaluate import run as evaluate_run
    from radt.train import train

    tmp = tmp_path_factory.mktemp("tracking")
    collect("maze", steps=600, out=tmp / "data", seed=0, workers=1, progress=False)
    cfg = load(
        "configs/maze.yaml",
        [
            f"data.path={tmp / 'data'}",
            f"run.root={tmp / 'runs'}",
            "model.n_layer=1",
            "model.embed_dim=32",
            "model.n_head=2",
            "train.steps=20",
            "train.ckpt_every=10",
            "train.eval_episodes=4",
            "train.log_every=5",
            "train.batch_size=8",
            "train.warmup_steps=5",
            "train.device=cpu",
            "record.sinks=[rrd,mcap]",
        ],
    )
    run = train(cfg, progress=False)
    evaluate_run(run, suite="in_dist", episodes=2, print_table=False)
    return run


@pytest.mark.slow
def test_trained_run_has_every_part(trained_run):
    run = trained_run
    info = json.loads((run / "run.json").read_text())
    assert info["name"] == run.name and info["env"] == "maze" and info["git_revision"]
    assert "torch" in info["versions"] and "numpy" in info["versions"]
    assert runs.load_config(run)["train"]["steps"] == 20
    assert runs.state_of(run) == "finished"
    kinds = {}
    for rec in runs.iter_metrics(run / "metrics.jsonl"):
        kinds.setdefault(rec["kind"], []).append(rec)
    assert set(kinds) == {"info", "train", "eval"}
    assert {"loss", "action_loss", "avoid_loss", "lr", "steps_per_s", "tokens_per_s"} <= set(kinds["train"][-1])
    assert [e["step"] for e in kinds["eval"]] == [10, 20]
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == ["step-000010.pt", "step-000020.pt"]
    assert (run / "trainer.pt").exists() and (run / "model.pt").exists()
    chosen = json.loads((run / "chosen.json").read_text())
    assert chosen["step"] in (10, 20)
    result = json.loads((run / "eval" / "in_dist-model.json").read_text())
    assert result["suite"] == "in_dist" and result["settings"][0]["setting"] == {"n_avoid": 1}
    # and radt.runs reads it all back
    (row,) = runs.list_runs(run.parent)
    assert (row["state"], row["step"], row["chosen_step"]) == ("finished", 20, chosen["step"])
    assert [c["step"] for c in runs.checkpoints(run)] == [10, 20]
    c = runs.curves(run)
    assert len(c["train"]["step"]) == 4 and np.isfinite(c["train"]["loss"]).all()


@pytest.mark.slow
def test_trained_run_has_its_recordings(trained_run):
    # the run directory holds the run's .rrd/.mcap when record.sinks asks for them
    found = {p.rsplit(".", 1)[1] for p in runs.recordings(trained_run)}
    assert found >= {"rrd", "mcap"}, f"train() with record.sinks=[rrd,mcap] wrote no recordings in {trained_run}"


def test_symlinks_and_escaping_names_are_not_runs_or_recordings(tmp_path):
    import os

    from radt.runs import RunError, list_runs, recordings, resolve_run

    root = tmp_path / "recordings"
    run = make_run(root, "a")
    outside = tmp_path / "secret.rrd"
    outside.write_bytes(b"x")
    os.symlink(outside, run / "link.rrd")
    (run / "own.rrd").write_bytes(b"y")
    assert [os.path.basename(p) for p in recordings(run)] == ["own.rrd"]
    os.symlink(run, root / "alias")
    assert [r["name"] for r in list_runs(root)] == ["a"]
    with pytest.raises(RunError):
        resolve_run("../recordings/a", root=root / "sub")
