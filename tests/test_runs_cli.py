"""The `radt-lab runs` command line (radt/cli/runs.py): its table, JSON and compare text; what it reads
(radt.runs) is tested in tests/runs/."""

import json

import numpy as np
from omegaconf import OmegaConf

from radt.cli import runs as runs_cli
from radt import cli
from radt import runs
from run_factory import make_run


def test_cli_table_is_aligned_and_json_parses(three_states, capsys):
    assert cli.main(["runs", str(three_states), "--sort", "state"]) == 0
    lines = capsys.readouterr().out.splitlines()
    header, rule, body = lines[0], lines[1], lines[2:5]
    assert [ln.split()[0] for ln in body] == ["c-crashed", "a-finished", "b-running"]
    col = header.index("STATE")
    assert all(ln[col:].split()[0] in ("crashed", "finished", "running") for ln in body)
    assert len(rule.split()) == len(runs_cli.RUN_HEADERS)

    assert cli.main(["runs", str(three_states), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["name"]: r["state"] for r in rows}["b-running"] == "running"

    a, b = three_states / "a-finished", three_states / "c-crashed"
    assert cli.main(["runs", "compare", str(a), str(b), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["differing"] == {}

    assert cli.main(["runs", "plot", "a-fin", "--root", str(three_states)]) == 2
    assert "needs --out FILE.png" in capsys.readouterr().err
    assert cli.main(["runs", "a", "b"]) == 2
    assert "runs compare a b" in capsys.readouterr().err


def test_compare_text_names_the_keys_filled_from_defaults(tmp_path):
    old, new = make_run(tmp_path, "old"), make_run(tmp_path, "new")
    cfg = OmegaConf.to_container(OmegaConf.load(old / "config.yaml"))
    del cfg["model"]["max_timestep"]  # made before the key existed
    cfg["model"]["future_knob"] = 3  # a key this code does not know
    (old / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    text = runs_cli.compare_text(runs.compare([old, new]))
    assert "made before it existed: model.future_knob ([2]), model.max_timestep ([1])" in text


def test_compare_text_gives_maze_mnc_in_the_papers_units_over_seeds(tmp_path):
    paths = [
        make_run(
            tmp_path, f"s{seed}", overrides=[f"train.seed={seed}"], suites={"default-model": {1: (m, 0.5), 3: (m, 0.4)}}
        )
        for seed, m in enumerate((0.02, 0.04, 0.06))
    ]
    text = runs_cli.compare_text(runs.compare(paths))
    assert "train.seed" in text and "seeds MNC" in text
    assert f"4.000±{np.std([2, 4, 6]):.3f}" in text  # 0.04 in 1e-2 units, std over the three seeds


def test_compare_text_shows_the_task_result_and_the_ablations_under_their_own_names(tmp_path):
    suites = {"in_dist-model": {1: (0.00261, 0.7)}, "in_dist-model-no-avoid": {1: (0.00185, 0.8)}}
    a, b = (
        make_run(
            tmp_path,
            n,
            overrides=[f"model.adelta={i}"],
            evals={50: (0.01, 0.5), 200: (0.02, 0.5)},
            steps=(50, 200),
            total=200,
            suites=suites,
        )
        for i, n in enumerate("ab")
    )
    text = runs_cli.compare_text(runs.compare([a, b]))
    task = text.split("evaluation: suite in_dist, prompt task (radt-lab eval)\n", 1)[1].split("\n\n", 1)[0]
    ablation = text.split("evaluation: suite in_dist, prompt no-avoid (ablation) (radt-lab eval)\n", 1)[1].split(
        "\n\n"
    )[0]
    assert "0.261" in task and "0.185" not in task and "0.185" in ablation
    assert text.index("prompt task") < text.index("prompt no-avoid")
    # one seed: n = 1 in the header, no ± in the cells; the maze unit goes with the value
    assert "[1] MNC (1e-2, n=1)" in task and "±" not in task
    chosen = text.split("chosen checkpoint", 1)[1].split("\n\n", 1)[0]
    assert "50 / 200" not in chosen and "[1] STEP" in chosen and "[1] MNC (1e-2, n=1)" in chosen


def test_runs_table_labels_the_maze_mnc_unit_where_fetch_shares_its_column(tmp_path, capsys):
    make_run(tmp_path, "m", evals={10: (0.045, 0.4)}, steps=(10,))
    assert cli.main(["runs", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "MNC (1e-2)" in out.splitlines()[0] and "4.5000" in out  # one env: the unit in the header
    make_run(tmp_path, "f", env="fetch", evals={10: (0.045, 0.4)}, steps=(10,))
    assert cli.main(["runs", str(tmp_path)]) == 0
    lines = {ln.split()[0]: ln for ln in capsys.readouterr().out.splitlines()[2:4]}
    assert "(1e-2)" not in lines["f"] and "0.0450" in lines["f"]
    assert "4.5000 (1e-2)" in lines["m"]  # per row: fetch and maze never in one unlabelled column


def _sweep_root(tmp_path):
    make_run(tmp_path, "solo", overrides=["model.n_layer=2"])
    make_run(tmp_path / "tune", "tune-t0", overrides=["model.n_layer=1"], evals={10: (0.05, 0.5), 20: (0.04, 0.6)})
    make_run(tmp_path / "tune", "tune-t1", overrides=["model.n_layer=2"], evals={10: (0.02, 0.58)})
    return tmp_path


def test_cli_groups_a_sweeps_trials_under_a_heading_and_filters(tmp_path, capsys):
    root = _sweep_root(tmp_path)
    assert cli.main(["runs", str(root), "--sort", "best.mnc"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines[2:6]] == ["solo", "sweep", "tune-t1", "tune-t0"]
    assert lines[3].startswith("sweep tune: 2 trials (2 finished); best trial tune-t1 (MNC (1e-2) 2.0000, SR 0.580)")
    assert len({len(ln) for ln in lines[:2]}) == 1  # header and rule as wide

    assert cli.main(["runs", str(root), "--where", "env=maze and model.n_layer=2", "--json"]) == 0
    assert sorted(r["name"] for r in json.loads(capsys.readouterr().out)) == ["solo", "tune-t1"]
    assert cli.main(["runs", str(root), "--where", "env=fetch"]) == 0
    assert "no runs under" in capsys.readouterr().err


def test_cli_bad_where_is_one_error_line(tmp_path, capsys):
    root = _sweep_root(tmp_path)
    for expr, said in (
        ("env=maze and", "expected a key"),
        ("model.nlayer=2", "did you mean model.n_layer"),
        ("env=maze or (sr>", "after 'sr' > expected a value"),
    ):
        assert cli.main(["runs", str(root), "--where", expr]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: --where") and said in err[0]


def test_cli_tag_and_note_show_in_the_table(tmp_path, capsys):
    root = _sweep_root(tmp_path)
    assert cli.main(["runs", "tag", "tune-t1", "baseline", "--root", str(root)]) == 0
    assert "tune-t1: tags baseline" in capsys.readouterr().out
    assert cli.main(["runs", "note", "solo", "the", "paper's", "settings", "--root", str(root)]) == 0
    assert capsys.readouterr().out.strip() == 'solo: note "the paper\'s settings"'
    assert cli.main(["runs", str(root)]) == 0
    out = capsys.readouterr().out
    row = next(ln for ln in out.splitlines() if ln.startswith("tune-t1"))
    assert row.split()[1] == "baseline"
    assert next(ln for ln in out.splitlines() if ln.startswith("solo")).endswith("the paper's settings")
    assert cli.main(["runs", "tag", "tune-t1", "baseline", "--remove", "--root", str(root), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["tags"] == []
    assert cli.main(["runs", "tag", "solo", "--root", str(root)]) == 2
    assert "expected `radt-lab runs tag RUN TAG [--remove]`" in capsys.readouterr().err


def test_cli_compare_sweep_ranks_and_writes_the_best_config(tmp_path, capsys):
    from radt.config import load

    root = _sweep_root(tmp_path)
    best = tmp_path / "best.yaml"
    assert cli.main(["runs", "compare", "tune", "--root", str(root), "--out", str(best)]) == 0
    out = capsys.readouterr().out
    table = out.split("best config", 1)[0]
    ranks = [ln.split()[:2] for ln in table.splitlines() if ln.strip()[:1].isdigit()]
    assert ranks == [["1", "tune-t1"], ["2", "tune-t0"]]
    assert "model.n_layer" in table and "n_layer: 2" in out
    cfg = load(best)  # the written YAML is a config train takes
    assert cfg.model.n_layer == 2 and cfg.run.name == ""
    assert cli.main(["runs", "compare", "solo", "--root", str(root)]) == 2  # one run is no sweep
    assert "at least two runs" in capsys.readouterr().err
