"""`radt-lab runs export --mlflow DIR` (radt.runs.export): run folders into a local MLflow file
store, read back through MLflow's own client. Skips where the mlflow extra is not installed."""

import os

import pytest

from lab.cli import main
from radt import runs
from run_factory import make_run

mlflow = pytest.importorskip("mlflow")


def test_runs_read_back_through_mlflows_client(tmp_path, capsys):
    from mlflow.tracking import MlflowClient

    root, store = tmp_path / "runs", tmp_path / "mlruns"
    a = make_run(root, "a", overrides=["model.n_layer=2"], ablations=True, evals={10: (0.05, 0.5), 20: (0.03, 0.52)})
    make_run(root, "b", state="crashed", steps=(10,), evals={10: (0.07, 0.4)})
    runs.tag(a, "baseline")
    runs.note(a, "the paper's settings")
    assert main(["runs", "export", "a", "b", "--root", str(root), "--mlflow", str(store)]) == 0
    assert "exported a as MLflow run" in capsys.readouterr().out

    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
    client = MlflowClient(tracking_uri=store.resolve().as_uri())
    exp = client.get_experiment_by_name("radt-lab")
    got = {r.info.run_name: r for r in client.search_runs([exp.experiment_id])}
    assert set(got) == {"a", "b"}
    ra = got["a"]
    assert ra.info.status == "FINISHED" and got["b"].info.status == "FAILED"
    assert ra.data.params["model.n_layer"] == "2" and ra.data.params["env.name"] == "maze"
    assert ra.data.tags["env"] == "maze" and ra.data.tags["radt.tag.baseline"] == "true"
    assert ra.data.tags["mlflow.note.content"] == "the paper's settings"
    # every train line's value by its step, the checkpoint evaluations and their ablations under eval/
    loss = client.get_metric_history(ra.info.run_id, "loss")
    assert [(m.step, m.value) for m in loss] == [(10, pytest.approx(0.1)), (20, pytest.approx(0.05))]
    mnc = {m.step: m.value for m in client.get_metric_history(ra.info.run_id, "eval/mnc")}
    assert mnc == {10: 0.05, 20: 0.03}
    z0 = {m.step: m.value for m in client.get_metric_history(ra.info.run_id, "eval/mnc_z0")}
    assert z0 == {10: pytest.approx(0.25), 20: pytest.approx(0.23)}
    assert ra.data.metrics["chosen/step"] == 20 and ra.data.metrics["chosen/mnc"] == 0.03
    # exported again: replaced, not doubled
    assert main(["runs", "export", "a", "--root", str(root), "--mlflow", str(store)]) == 0
    assert sorted(r.info.run_name for r in client.search_runs([exp.experiment_id])) == ["a", "b"]


def test_export_needs_a_target_and_a_folder(tmp_path, capsys):
    root = tmp_path / "runs"
    make_run(root, "a")
    (tmp_path / "file").write_text("x")
    for argv, says in (
        (["runs", "export", "a", "--root", str(root)], "--tensorboard DIR (event files) or --mlflow DIR"),
        (["runs", "export", "a", "--root", str(root), "--mlflow", str(tmp_path / "file")], "a file; expected a folder"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and says in err[0], err
