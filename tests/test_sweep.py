"""Sweeps (radt/sweep.py): sweep files and the trials they draw (no Ray needed), then a 2-trial tiny
sweep on a local Ray of 2 CPUs, its resume after the driver is killed, and a Ctrl-C (these skip without Ray)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from radt import runs
from radt.sweep import SweepError, SweepSpec, check_spec, expand, load_spec, trial_config

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "configs" / "sweeps").glob("*.yaml"))


def spec(**kw) -> SweepSpec:
    kw.setdefault("name", "s")
    s = SweepSpec(**kw)
    check_spec(s)
    return s


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_sweeps_draw_trials_that_load(path, monkeypatch):
    monkeypatch.chdir(ROOT)  # their base is relative to the repository
    s = load_spec(path)
    trials = expand(s)
    assert len(trials) == s.num_samples
    for i, values in enumerate(trials):
        cfg = trial_config(s, i, values)
        assert cfg.model.embed_dim == 64 * cfg.model.n_head  # the paper fixes embed_dim to 64 * n_head
        assert cfg.run.name == f"{s.name}-t{i:03d}" and Path(cfg.run.root).name == s.name
    assert expand(s) == trials  # the same file draws the same trials


def test_paper_spaces_are_tables_3_and_4(monkeypatch):
    monkeypatch.chdir(ROOT)
    space = load_spec(ROOT / "configs/sweeps/maze-paper.yaml").space
    assert space["model.n_head"] == {"choice": [1, 3, 4, 6, 12]} and space["model.n_layer"] == {"choice": [3, 6, 12]}
    assert space["model.adelta"] == {"choice": [0, 1, 2, 3]}
    assert space["train.batch_size"] == {"choice": [32, 64, 128, 256]} and space["train.lr"] == {"choice": [1e-4, 1e-5]}
    assert space["train.warmup_steps"] == {"choice": [500, 1000]} and space["train.alpha"] == {
        "loguniform": [0.1, 10.0]
    }
    assert (space["train.T_0"], space["train.T_mult"], space["train.weight_decay"]) == (1000, 1, 1e-4)


def test_draws_cross_the_grid_and_seed_repeats_share_their_values():
    s = spec(
        num_samples=3,
        space={
            "model.adelta": {"uniform": [0.0, 3.0]},
            "train.lr": {"loguniform": [1e-5, 1e-3]},
            "model.n_layer": {"randint": [1, 4]},
            "relabel.sampler": {"grid": ["uniform", "limited"]},
            "train.seed": [0, 1],
            "train.T_0": 500,
        },
    )
    trials = expand(s)
    assert len(trials) == 3 * 2 * 2
    for draw in range(3):
        block = trials[draw * 4 : (draw + 1) * 4]
        assert [(t["relabel.sampler"], t["train.seed"]) for t in block] == [
            ("uniform", 0),
            ("uniform", 1),
            ("limited", 0),
            ("limited", 1),
        ]
        assert len({(t["model.adelta"], t["train.lr"], t["model.n_layer"]) for t in block}) == 1
    assert all(
        0 <= t["model.adelta"] <= 3
        and 1e-5 <= t["train.lr"] <= 1e-3
        and t["model.n_layer"] in (1, 2, 3)
        and t["train.T_0"] == 500
        for t in trials
    )
    assert len({t["model.adelta"] for t in trials}) == 3  # each draw its own
    assert expand(s, num_samples=1) == trials[:4]
    with pytest.raises(SweepError, match="--num-samples 0: expected an integer >= 1"):
        expand(s, num_samples=0)


@pytest.mark.parametrize(
    "kw,message",
    [
        (
            {"space": {"model.nlayer": {"choice": [1]}}},
            "space key 'model.nlayer' is not a config key .*did you mean model.n_layer",
        ),
        (
            {"space": {"model.adelta": {"uniform": [3, 1]}}},
            "uniform \\[3, 1\\]; expected \\[low, high\\] numbers, low < high",
        ),
        ({"space": {"train.lr": {"loguniform": [0, 1]}}}, "expected \\[low, high\\], 0 < low < high"),
        ({"space": {"model.n_layer": {"pick": [1]}}}, "expected one of choice, uniform"),
        ({"space": {"model.n_layer": []}}, "an empty list"),
        (
            {"space": {"model.embed_dim": {"times": [64, "model.n_head"]}}},
            "times names 'model.n_head'; expected another key",
        ),
        ({"name": "a/b"}, "name 'a/b'; expected a folder name"),
        ({"num_samples": 0}, "num_samples 0; expected an integer >= 1"),
        ({"cpu": 0}, "resources.cpu 0; expected a number > 0"),
        ({"base": "configs/none.yaml"}, "base 'configs/none.yaml' does not exist"),
        ({"scheduler": {"hyperband": {}}}, "scheduler .*expected \\{asha:"),
        ({"overrides": ["train.steps"]}, "override 'train.steps'; expected key=value"),
    ],
)
def test_bad_sweep_specs_name_the_value_and_what_was_expected(kw, message):
    with pytest.raises(SweepError, match=message):
        spec(**kw)


def test_bad_sweep_files_and_trials(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("space: {model.n_layer: [1]}\nnum_sample: 3\n")
    with pytest.raises(SweepError, match="unknown key\\(s\\) num_sample"):
        load_spec(f)
    with pytest.raises(SweepError, match="does not exist; the shipped ones are in configs/sweeps/"):
        load_spec(tmp_path / "none.yaml")
    s = spec(space={"model.n_head": {"choice": [3]}, "model.embed_dim": 64})  # 64 % 3: the config's own check
    with pytest.raises(SweepError, match="trial 0 .*model.embed_dim=64 must be divisible by model.n_head=3"):
        trial_config(s, 0, expand(s)[0])


def test_a_sweep_folder_refuses_other_trials(tmp_path):
    from radt.sweep import _write_sweep_file

    s = spec(root=str(tmp_path), space={"model.n_layer": {"choice": [1, 2, 3]}}, num_samples=2)
    _write_sweep_file(s, expand(s))
    _write_sweep_file(s, expand(s))  # the same trials: a resume
    with pytest.raises(SweepError, match="with 2 other trials .*expected the same ones to resume it"):
        _write_sweep_file(s, expand(s, num_samples=3))


# -- on Ray ------------------------------------------------------------------------------------------


def tiny_sweep_file(tmp_path, data, steps, concurrent, scheduler="") -> Path:
    f = tmp_path / "tiny.yaml"
    f.write_text(f"""name: tiny
base: {ROOT / "configs/maze-small.yaml"}
root: {tmp_path / "runs"}
overrides: [data.path={data}, train.steps={steps}, train.ckpt_every=4, train.eval_episodes=2, train.log_every=2,
            train.batch_size=4, model.n_head=2, model.embed_dim=16, model.max_timestep=512, train.eval_ablations=false,
            relabel.w_max=0.4, train.device=cpu]
num_samples: 2
max_concurrent: {concurrent}
resources: {{cpu: 1}}
{scheduler}
space:
  model.n_layer: {{choice: [1, 2]}}
  model.adelta: {{uniform: [0.0, 2.0]}}
""")
    return f


def sweep_cmd(f) -> list[str]:
    return [sys.executable, "-m", "lab.cli", "sweep", str(f), "--num-cpus", "2"]


@pytest.fixture
def ray_env():
    pytest.importorskip("ray.tune")
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0", RAY_DEDUP_LOGS="0")
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


@pytest.mark.slow
def test_tiny_sweep_on_local_ray(tiny_maze, tmp_path, ray_env):
    f = tiny_sweep_file(
        tmp_path,
        tiny_maze.meta["path"],
        steps=8,
        concurrent=2,
        scheduler="scheduler: {asha: {grace_period: 1, reduction_factor: 2}}",
    )
    done = subprocess.run(sweep_cmd(f), cwd=tmp_path, env=ray_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:] + done.stdout[-3000:]
    folder = tmp_path / "runs" / "tiny"
    trials = runs.sweep_trials(folder)
    assert [t.name for t in trials] == ["tiny-t000", "tiny-t001"]
    sweep = json.loads((folder / "sweep.json").read_text())
    for t, values in zip(trials, sweep["trials"]):
        cfg = runs.load_config(t)
        assert cfg["model"]["n_layer"] == values["model.n_layer"] and cfg["model"]["adelta"] == values["model.adelta"]
        assert json.loads((t / "run.json").read_text())["sweep"] == "tiny"
        # ASHA may stop one at the first checkpoint; anything else, say what the trial's status says
        assert runs.state_of(t) in ("finished", "stopped"), (t / "status.json").read_text()
    rows = runs.list_runs(tmp_path / "runs")
    assert {r["sweep"] for r in rows} == {"tiny"} and len(rows) == 2
    assert "RANK" in done.stdout and "best config" in done.stdout
    assert runs.rank_sweep(folder)["best"] is not None


def _descendants(pid: int) -> list[int]:
    """Every live process under pid (children of children...), read from /proc."""
    kids: dict[int, list[int]] = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                ppid = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            kids.setdefault(ppid, []).append(int(d.name))
    out, todo = [], [pid]
    while todo:
        for k in kids.get(todo.pop(), []):
            out.append(k)
            todo.append(k)
    return out


def _wait_for(done, driver, timeout: float, what: str) -> None:
    """Poll `done()` until it holds; fail at once if the driver ended first, or after `timeout` s."""
    deadline = time.monotonic() + timeout
    while not done():
        assert driver.poll() is None, f"the sweep ended before {what}"
        assert time.monotonic() < deadline, f"the sweep stalled before {what}"
        time.sleep(0.2)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie is not alive
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def _end(pids: set[int], grace: float = 20.0) -> None:
    """Ray's agents can outlive their driver: wait for the ones this test started to exit on their own
    (their end is the event, not a fixed sleep), then SIGKILL whichever is still there."""
    deadline = time.monotonic() + grace
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.2)
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


class _Watch:
    """The driver's descendants, gathered while it runs (they are gone from /proc once it is killed)."""

    def __init__(self, driver):
        self.driver, self.pids = driver, set()

    def __call__(self, done):
        def check():
            self.pids.update(_descendants(self.driver.pid))
            return done()

        return check


@pytest.mark.slow
def test_sweep_resumes_after_its_driver_is_killed(tiny_maze, tmp_path, ray_env):
    f = tiny_sweep_file(tmp_path, tiny_maze.meta["path"], steps=60, concurrent=1)
    folder = tmp_path / "runs" / "tiny"
    first, second = folder / "tiny-t000", folder / "tiny-t001"
    driver = subprocess.Popen(
        sweep_cmd(f), cwd=tmp_path, env=ray_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    watch = _Watch(driver)
    try:  # trial 0 done, trial 1 past its first checkpoint
        _wait_for(watch(lambda: (second / "trainer.pt").exists()), driver, 240, "the kill")
        watch.pids.update(_descendants(driver.pid))
        driver.kill()  # SIGKILL: no finally, no Tune shutdown
        driver.wait()
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        _end(watch.pids)
    assert runs.read_json(first / "status.json")["state"] == "finished"
    first_metrics = (first / "metrics.jsonl").read_text()
    cut_at = max(e["step"] for e in runs.iter_metrics(second / "metrics.jsonl") if e.get("kind") == "eval")
    assert cut_at < 60

    # a planted Tune state: restoring it would unpickle tuner.pkl, which runs what it names
    marker = tmp_path / "unpickled"
    import pickle

    class Payload:
        def __reduce__(self):
            return (Path.write_text, (marker, "ran"))

    (folder / ".tune").mkdir(exist_ok=True)
    (folder / ".tune" / "tuner.pkl").write_bytes(pickle.dumps(Payload()))
    done = subprocess.run(sweep_cmd(f), cwd=tmp_path, env=ray_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:] + done.stdout[-3000:]
    assert not marker.exists()  # set aside unread: the resume came from the run folders
    assert (folder / ".tune-previous" / "tuner.pkl").exists()
    assert (first / "metrics.jsonl").read_text() == first_metrics  # the finished trial is kept, not retrained
    lines = list(runs.iter_metrics(second / "metrics.jsonl"))
    assert sum(1 for e in lines if e["kind"] == "info") == 1  # resumed from its checkpoint, not restarted
    assert [e["step"] for e in lines if e["kind"] == "eval"] == list(range(4, 61, 4))
    assert [runs.state_of(t) for t in (first, second)] == ["finished", "finished"]


def test_missing_data_is_one_line_in_seconds_before_ray_starts(tmp_path, capsys, monkeypatch):
    from lab.cli import main

    monkeypatch.chdir(tmp_path)
    f = tiny_sweep_file(tmp_path, tmp_path / "no-data", steps=8, concurrent=1)
    monkeypatch.setitem(sys.modules, "ray", None)  # were Ray imported, the error would be "needs Ray Tune"
    t0 = time.monotonic()
    assert main(["sweep", str(f)]) == 2
    took = time.monotonic() - t0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith(
        f"error: {f}: every trial (tiny-t000, ...): data.path {tmp_path / 'no-data'}: "
        "no such dataset folder; collect it with `radt-lab collect maze"
    ), err[0]
    assert took < 20, took  # the checks alone: no Ray, no trial
    assert not (tmp_path / "runs").exists()  # refused before the sweep folder is made


def test_trials_that_differ_in_inputs_are_each_checked(tiny_maze, tmp_path):
    from radt.sweep import check_trials

    s = spec(
        root=str(tmp_path),
        base=str(ROOT / "configs/maze-small.yaml"),
        space={"data.path": [tiny_maze.meta["path"], str(tmp_path / "gone")]},
    )
    with pytest.raises(SweepError, match=r"trial s-t001: data.path .*gone: no such dataset folder"):
        check_trials(s, expand(s))
    s = spec(
        root=str(tmp_path),
        base=str(ROOT / "configs/maze-small.yaml"),
        overrides=[f"data.path={tiny_maze.meta['path']}"],
        space={"env.name": ["maze", "fetch"]},
    )
    with pytest.raises(SweepError, match="trial s-t001: data.path .* holds 'maze' data but env.name='fetch'"):
        check_trials(s, expand(s))


def test_an_earlier_drivers_tune_state_is_set_aside_unread(tmp_path):
    import pickle

    from radt.sweep import set_aside_tune_state

    marker = tmp_path / "unpickled"

    class Payload:
        def __reduce__(self):
            return (Path.write_text, (marker, "ran"))

    assert set_aside_tune_state(tmp_path) is None  # no earlier state: nothing to do
    for round_ in range(2):  # an older .tune-previous gives way to the newer one
        (tmp_path / ".tune").mkdir()
        (tmp_path / ".tune" / "tuner.pkl").write_bytes(pickle.dumps(Payload()))
        (tmp_path / ".tune" / "round").write_text(str(round_))
        assert set_aside_tune_state(tmp_path) == tmp_path / ".tune-previous"
    assert not (tmp_path / ".tune").exists() and (tmp_path / ".tune-previous" / "round").read_text() == "1"
    assert not marker.exists()


@pytest.mark.slow
def test_every_trial_failing_is_one_error_and_each_is_printed_by_name(tiny_maze, tmp_path, ray_env):
    # passes the checks before Ray (the data is there) and fails in training: a timestep past the
    # model's embedding table
    f = tiny_sweep_file(tmp_path, tiny_maze.meta["path"], steps=8, concurrent=2)
    f.write_text(f.read_text().replace("model.max_timestep=512", "model.max_timestep=2"))
    done = subprocess.run(sweep_cmd(f), cwd=tmp_path, env=ray_env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr[-3000:]
    said = [ln for ln in done.stderr.splitlines() if ln.startswith("sweep tiny: trial ")]
    assert sorted(ln.split()[3] for ln in said) == ["tiny-t000", "tiny-t001"] and all("failed: " in ln for ln in said)
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: sweep tiny: every trial failed (2); the first, tiny-t00"), last


def test_cli_sweep_errors_are_one_line(tmp_path, capsys, monkeypatch):
    from lab.cli import main

    monkeypatch.chdir(tmp_path)
    f = tmp_path / "s.yaml"
    f.write_text("space: {model.n_layer: {choice: [1, 2]}}\n")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the sweep extra were not installed
    for argv, said in (
        (["sweep", str(tmp_path / "none.yaml")], "does not exist"),
        (["sweep", str(f), "--num-samples", "0"], "--num-samples 0: expected an integer >= 1"),
        (["sweep", str(f), "--max-concurrent", "-1"], "--max-concurrent -1: expected an integer >= 0"),
        # the trials' data are checked before Ray is imported: missing data is the one line
        (["sweep", str(f)], "trial s-t000: data.path"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: ") and said in err[0], err
    assert not (tmp_path / "recordings").exists()  # refused before the sweep folder is made


@pytest.mark.slow
@pytest.mark.parametrize("sig,group", [(signal.SIGINT, True), (signal.SIGTERM, False)], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_or_sigterm_marks_the_cut_off_trial_interrupted(tiny_maze, tmp_path, ray_env, sig, group):
    f = tiny_sweep_file(tmp_path, tiny_maze.meta["path"], steps=60, concurrent=1)
    trial = tmp_path / "runs" / "tiny" / "tiny-t000"
    # its own session, so a Ctrl-C goes to the driver and the Ray processes it started, as a terminal's;
    # a SIGTERM goes to the driver alone, as `kill PID` sends it
    driver = subprocess.Popen(
        sweep_cmd(f),
        cwd=tmp_path,
        env=ray_env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    watch = _Watch(driver)
    try:
        _wait_for(watch(lambda: (trial / "trainer.pt").exists()), driver, 240, "the signal")
        watch.pids.update(_descendants(driver.pid))
        if group:
            os.killpg(driver.pid, sig)
        else:
            driver.send_signal(sig)
        _, err = driver.communicate(timeout=120)
    finally:
        if driver.poll() is None:
            driver.kill()
            driver.wait()
        _end(watch.pids)
    assert driver.returncode == 130, err[-3000:]
    assert "sweep tiny interrupted" in err and "to resume it" in err
    # no native stack dumps (absl's "*** SIGTERM received", faulthandler's "Fatal Python error"), no traceback
    for dump in ("*** SIG", "Fatal Python error", "Traceback (most recent call last)", "Stack (most recent call"):
        assert dump not in err, err[-3000:]
    assert runs.state_of(trial) == "interrupted"


def test_a_signal_swallowed_inside_a_ray_call_still_stops_the_sweep():
    # Ray's C++ wait polls the signals and turns a KeyboardInterrupt into a status, so one Ctrl-C can
    # vanish there (the flaky Ctrl-C test above ran its sweep to the end): the driver's handler latches
    # it, and the sweep's Tune callback raises it at the next step of Tune's loop
    pytest.importorskip("ray.tune")
    from radt import sweep

    cb = sweep._error_callback("tiny")
    sweep._SIGNALLED.clear()
    cb.on_step_begin(0, [])  # nothing signalled: nothing raised
    try:
        sweep._interrupt(signal.SIGINT, None)
    except KeyboardInterrupt:
        pass  # as Ray's signal check swallows it
    with pytest.raises(KeyboardInterrupt):
        cb.on_step_begin(1, [])
    sweep._SIGNALLED.clear()
