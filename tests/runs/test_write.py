import os
import subprocess
import sys

from radt import runs


def test_selection_rule_lowest_mnc_within_005_of_best_sr():
    evals = [
        {"step": 500, "mnc": 0.02, "success_rate": 0.50},  # lowest MNC but SR far from best
        {"step": 1000, "mnc": 0.10, "success_rate": 0.98},  # best SR
        {"step": 1500, "mnc": 0.06, "success_rate": 0.94},  # within 0.05, lower MNC -> chosen
        {"step": 2000, "mnc": 0.04, "success_rate": 0.92},  # 0.06 below best: excluded
    ]
    assert runs.select_checkpoint(evals)["step"] == 1500
    assert runs.select_checkpoint([]) is None


def test_selection_ties_prefer_higher_sr_then_earlier():
    evals = [
        {"step": 1, "mnc": 0.1, "success_rate": 0.9},
        {"step": 2, "mnc": 0.1, "success_rate": 0.95},
        {"step": 3, "mnc": 0.1, "success_rate": 0.95},
    ]
    assert runs.select_checkpoint(evals)["step"] == 2


def test_state_running_finished_crashed(tmp_path):
    run = tmp_path / "r"
    run.mkdir()
    assert runs.state_of(run) == "new"
    runs.set_status(run, "running")
    assert runs.state_of(run) == "running"  # this process is alive
    runs.set_status(run, "finished")
    assert runs.state_of(run) == "finished"
    # a process that wrote "running" and was killed
    code = f"from radt import runs; import pathlib, os; runs.set_status(pathlib.Path({str(run)!r}), 'running'); os._exit(0)"
    subprocess.run([sys.executable, "-c", code], check=True)
    assert runs.read_json(run / "status.json")["pid"] != os.getpid()
    assert runs.state_of(run) == "crashed"


def test_metrics_truncate_after(tmp_path):
    log = runs.MetricsLog(tmp_path / "m.jsonl")
    for s in (50, 100, 150):
        log.write({"kind": "train", "step": s})
    log.truncate_after(100)
    assert [r["step"] for r in log.read()] == [50, 100]
