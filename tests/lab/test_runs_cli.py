"""The `radt-lab runs` command line (lab/runs_cli.py): its table, JSON and compare text; what it reads
(radt.tracking) is tested in tests/test_tracking.py."""

import json

import numpy as np
from omegaconf import OmegaConf

from lab import cli, runs_cli
from radt import tracking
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
    text = runs_cli.compare_text(tracking.compare([old, new]))
    assert "made before it existed: model.future_knob ([2]), model.max_timestep ([1])" in text


def test_compare_text_gives_maze_mnc_in_the_papers_units_over_seeds(tmp_path):
    paths = [make_run(tmp_path, f"s{seed}", overrides=[f"train.seed={seed}"],
                      suites={"default-model": {1: (m, 0.5), 3: (m, 0.4)}})
             for seed, m in enumerate((0.02, 0.04, 0.06))]
    text = runs_cli.compare_text(tracking.compare(paths))
    assert "train.seed" in text and "seeds MNC" in text
    assert f"4.000±{np.std([2, 4, 6]):.3f}" in text  # 0.04 in 1e-2 units, std over the three seeds
