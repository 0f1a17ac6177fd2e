import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def one_torch_thread():
    """Tiny models gain nothing from intra-op threads, and on a loaded shared machine OpenMP's
    waiting for a descheduled second thread makes each op tens of milliseconds slower."""
    import torch

    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="session")
def tiny_maze(tmp_path_factory):
    """A 900-step random-policy maze dataset (3 episodes), made once per test session."""
    from radt.data.collect import collect

    return collect("maze", steps=900, out=tmp_path_factory.mktemp("data") / "maze", workers=1, progress=False)


@pytest.fixture(scope="session")
def tiny_fetch(tmp_path_factory):
    from radt.data.collect import collect

    return collect("fetch", steps=500, out=tmp_path_factory.mktemp("data") / "fetch", workers=1, progress=False)


# -- run folders in each state (radt.runs' and the runs CLI's tests) --------------------------------


@pytest.fixture
def live_pid():
    proc = subprocess.Popen(["sleep", "30"])
    try:
        yield proc.pid
    finally:
        proc.kill()
        proc.wait()


@pytest.fixture
def dead_pid():
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()  # exited and reaped: the pid names no process
    return proc.pid


@pytest.fixture
def three_states(tmp_path, live_pid, dead_pid):
    """Three maze runs: finished, running (a live pid of this host) and crashed (a dead one)."""
    from run_factory import make_run

    make_run(tmp_path, "a-finished")
    make_run(tmp_path, "b-running", state="running", pid=live_pid, steps=(10,))
    make_run(tmp_path, "c-crashed", state="running", pid=dead_pid, steps=(10, 15), evals={10: (0.2, 0.1)})
    return tmp_path
