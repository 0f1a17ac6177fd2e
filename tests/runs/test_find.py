"""Finding runs (radt.runs: listing, query, marks, sweeps): --where expressions, sorting by config keys, tags and notes, sweeps
as folders of run folders and their ranking by the selection rule, on run folders made by hand."""

import json

import pytest

from radt import runs
from radt.runs import ExprError, RunError
from run_factory import make_run


@pytest.fixture
def found(tmp_path):
    """Two runs of their own, and a sweep folder of three maze trials (one with nothing chosen)."""
    make_run(tmp_path, "solo", overrides=["model.n_layer=2", "model.adelta=1.0"])
    make_run(tmp_path, "fetch1", env="fetch", evals={10: (0.5, 0.9)}, steps=(10,))
    sweep = tmp_path / "tune"
    make_run(sweep, "tune-t0", overrides=["model.n_layer=1"], evals={10: (0.05, 0.5), 20: (0.04, 0.6)})
    make_run(sweep, "tune-t1", overrides=["model.n_layer=2"], evals={10: (0.02, 0.58)})
    make_run(sweep, "tune-t2", overrides=["model.n_layer=3"], evals={}, steps=(10,))
    return tmp_path


def names(rows):
    return [r["name"] for r in rows]


def test_list_runs_includes_a_sweeps_trials(found):
    rows = {r["name"]: r for r in runs.list_runs(found)}
    assert set(rows) == {"solo", "fetch1", "tune-t0", "tune-t1", "tune-t2"}
    assert rows["tune-t1"]["sweep"] == "tune" and rows["solo"]["sweep"] is None
    assert runs.resolve_run("tune-t1", found) == found / "tune" / "tune-t1"  # a trial by its name


@pytest.mark.parametrize(
    "expr,want",
    [
        ("env=maze and model.n_layer=2", ["solo", "tune-t1"]),
        ("env=fetch or model.n_layer>=3", ["fetch1", "tune-t2"]),
        ("n_layer<2", ["fetch1", "tune-t0"][1:]),  # fetch1 has n_layer 4, the default
        ("model.adelta=1", ["solo"]),  # 1 matches 1.0
        ("sweep=tune and (best.sr>0.59 or mnc<=0.02)", ["tune-t0", "tune-t1"]),
        ("sweep!=tune", ["solo", "fetch1"]),  # a run without the value matches !=
        ("mnc>0", ["solo", "fetch1", "tune-t0", "tune-t1"]),  # and no ordering
        ("state = 'finished' AND env == maze", ["solo", "tune-t0", "tune-t1", "tune-t2"]),
        ("record.sinks=rrd", []),
    ],
)
def test_where_filters_on_columns_and_config_keys(found, expr, want):
    rows = runs.list_runs(found)
    assert sorted(names(runs.where(rows, expr))) == sorted(want)


@pytest.mark.parametrize(
    "expr,message",
    [
        ("", "expected a comparison such as env=maze, got the end of the expression"),
        ("env=maze and", "expected a key .* got the end of the expression"),
        ("env maze", "after 'env' expected an operator \\(=, !=, <, >, <=, >=\\), got 'maze'"),
        ("env=", "after 'env' = expected a value"),
        ("(env=maze", "expected '\\)' to close the '\\(' at character 1"),
        ("env=maze)", "expected 'and', 'or' or the end of the expression, got '\\)'"),
        ("env='maze", "an unclosed quote '"),
        ("env=maze and or", "expected a key .* got 'or'"),
        ("a!b", "got '!'"),
        ("import os", "after 'import' expected an operator"),
    ],
)
def test_bad_expressions_name_the_token_and_what_was_expected(found, expr, message):
    with pytest.raises(ExprError, match=message):
        runs.where(runs.list_runs(found), expr)


def test_where_refuses_unknown_keys_and_type_mismatches(found):
    rows = runs.list_runs(found)
    with pytest.raises(RunError, match="'model.nlayer': unknown key.*did you mean model.n_layer"):
        runs.where(rows, "env=maze or model.nlayer=2")  # the key of a branch never reached too
    with pytest.raises(RunError, match="model.n_layer < 'two': model.n_layer holds numbers; expected a number"):
        runs.where(rows, "n_layer<two")
    with pytest.raises(RunError, match="tags holds a list; expected = or !="):
        runs.where(rows, "tags>a")
    with pytest.raises(RunError, match="'knob': ambiguous; expected one of a.knob, b.knob"):
        runs.resolve_key("knob", {"a.knob", "b.knob"}, "--where key")


def test_sort_by_config_keys_and_best_aliases_missing_last(found):
    rows = runs.list_runs(found)
    assert names(runs.sort_runs(rows, "best.mnc")) == ["tune-t1", "solo", "tune-t0", "fetch1", "tune-t2"]
    by_layers = names(runs.sort_runs(rows, "model.n_layer", descending=True))
    assert by_layers[:2] == ["fetch1", "tune-t2"] and by_layers[-1] == "tune-t0"
    assert names(runs.sort_runs(rows, "n_layer")) == names(runs.sort_runs(rows, "model.n_layer"))
    with pytest.raises(RunError, match="--sort 'speed': unknown key"):
        runs.sort_runs(rows, "speed")


def test_tags_and_notes_live_in_the_run_folder(found):
    run = found / "solo"
    assert runs.tag(run, "baseline") == ["baseline"]
    assert runs.tag(run, "paper") == ["baseline", "paper"]
    assert runs.tag(run, "baseline") == ["baseline", "paper"]  # once
    assert runs.note(run, "  the paper's\nsettings ") == "the paper's settings"
    assert json.loads((run / "tags.json").read_text()) == {
        "tags": ["baseline", "paper"],
        "note": "the paper's settings",
    }
    assert runs.tag(run, "baseline", remove=True) == ["paper"]
    row = runs.summary(run)
    assert row["tags"] == ["paper"] and row["note"] == "the paper's settings"
    assert names(runs.where(runs.list_runs(found), "tags=paper")) == ["solo"]
    with pytest.raises(RunError, match="has no such tag"):
        runs.tag(run, "nope", remove=True)
    with pytest.raises(RunError, match="tag 'two words': expected 1-64 letters"):
        runs.tag(run, "two words")
    with pytest.raises(RunError, match="not a run directory"):
        runs.note(found / "tune", "x")
    assert not list(run.glob(".tags.json.*"))  # no temporary file left behind


def test_rank_sweep_by_the_selection_rule(found):
    r = runs.rank_sweep("tune", found)
    assert r["sweep"] == "tune" and r["differing"] == {"model.n_layer": [1, 2, 3]}
    # t0 has the best SR (0.60); t1 is within 0.05 of it with a lower MNC: the rule picks t1
    assert [(e["rank"], [r["trials"][i]["name"] for i in e["runs"]]) for e in r["ranking"]] == [
        (1, ["tune-t1"]),
        (2, ["tune-t0"]),
        (3, ["tune-t2"]),
    ]
    assert r["ranking"][2]["n"] == 0 and r["ranking"][2]["mnc"] is None
    assert r["best"]["run"].endswith("tune-t1")
    assert r["best"]["config"]["model"]["n_layer"] == 2 and r["best"]["config"]["run"]["name"] == ""
    assert runs.rank_sweep(found / "tune")["sweep"] == "tune"  # by path too


def test_rank_sweep_averages_seed_repeats(tmp_path):
    for lr, seeds in (("1e-4", {0: (0.04, 0.6), 1: (0.06, 0.6)}), ("3e-4", {0: (0.03, 0.6), 1: (0.03, 0.4)})):
        for seed, ev in seeds.items():
            make_run(
                tmp_path / "s",
                f"lr{lr}-s{seed}",
                overrides=[f"train.lr={lr}", f"train.seed={seed}"],
                evals={10: ev},
                steps=(10,),
            )
    r = runs.rank_sweep(tmp_path / "s")
    first, second = r["ranking"]
    # 3e-4: mean SR 0.5 is not within 0.05 of 0.6, so 1e-4 (mean MNC 0.05) ranks first despite its MNC
    assert first["config"] == {"train.lr": 0.0001} and first["n"] == 2
    assert first["mnc"] == pytest.approx(0.05) and first["mnc_std"] == pytest.approx(0.01)
    assert second["config"] == {"train.lr": 0.0003} and second["success_rate"] == pytest.approx(0.5)


def test_sweep_named_in_run_json_and_bad_sweeps(tmp_path):
    from radt.io import write_json

    for i in range(2):
        run = make_run(tmp_path, f"r{i}", evals={10: (0.1 * (i + 1), 0.5)}, steps=(10,))
        info = json.loads((run / "run.json").read_text())
        write_json(run / "run.json", dict(info, sweep="remote"))
    assert [t.name for t in runs.resolve_sweep("remote", tmp_path)[1]] == ["r0", "r1"]
    assert runs.rank_sweep("remote", tmp_path)["best"]["run"].endswith("r0")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunError, match="holds no trial run folders yet"):
        runs.resolve_sweep("empty", tmp_path)
    with pytest.raises(RunError, match="sweep 'nope': not a folder of run folders"):
        runs.resolve_sweep("nope", tmp_path)


def test_parallel_plot_of_a_sweep(found, tmp_path, capsys):
    from lab import cli

    out = tmp_path / "out" / "par.png"
    assert runs.plot_parallel("tune", out, found, dpi=40) == out
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="expected a .png"):
        runs.plot_parallel("tune", tmp_path / "par.pdf", found)
    assert (
        cli.main(["runs", "plot", "tune", "--parallel", "--out", str(tmp_path / "cli.png"), "--root", str(found)]) == 0
    )
    assert (tmp_path / "cli.png").exists()
    assert cli.main(["runs", "plot", "tune", "solo", "--parallel", "--out", str(out), "--root", str(found)]) == 2
    assert "expected one SWEEP" in capsys.readouterr().err
