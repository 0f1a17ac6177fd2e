"""A writer killed with SIGKILL mid-run leaves recordings readable up to their last flush."""

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from radt import record

N_FLUSHED = 40

CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {test_dir!r})
    from test_crash import event
    from radt import record
    rec = record.open_recorder({prefix!r}, write_footer=False)
    for i in range({n}):
        rec.emit(event(i))
    rec.flush()
    print("FLUSHED", flush=True)
    for i in range({n}, {n} + 5):   # after the flush: may or may not reach the disk
        rec.emit(event(i))
    time.sleep(60)
""")


def event(i: int):
    """Event i of the child's run: a mix of kinds, rebuilt here to compare."""
    rng = np.random.default_rng(i)
    if i % 3 == 0:
        return record.Scalars(step=i, values={"loss": float(rng.random())})
    if i % 3 == 1:
        return record.Attention(episode=i, step=0, array=rng.random((4, 4, 1, 110), dtype=np.float32))
    T = 50
    return record.Rollout(
        episode=i,
        env="fetch",
        states=rng.random((T + 1, 10), dtype=np.float32),
        actions=rng.random((T, 4), dtype=np.float32),
        costs=np.zeros(T),
        inside=np.zeros((T, 1), bool),
    )


@pytest.mark.timeout(120)
def test_killed_writer_leaves_a_readable_prefix(tmp_path):
    prefix = tmp_path / "run"
    code = CHILD.format(test_dir=os.path.dirname(__file__), prefix=str(prefix), n=N_FLUSHED)
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        line = child.stdout.readline()
        assert line.strip() == "FLUSHED", f"child did not reach its flush (said {line!r}, rc {child.poll()})"
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    for suffix in (".rrd", ".mcap"):
        back = list(record.read(prefix.with_suffix(suffix)))
        assert N_FLUSHED <= len(back) <= N_FLUSHED + 5, (suffix, len(back))
        for i, ev in enumerate(back):
            assert record.events_equal(ev, event(i)), (suffix, i)
    # the real tools: a killed .rrd fails `rerun rrd verify` (no footer) until repaired; a killed .mcap
    # cannot be read by the seeking reader until repaired; both repaired files read back the same events
    from mcap.reader import make_reader

    from radt.record.repair import repair, rerun_cli

    for suffix in (".rrd", ".mcap"):
        fixed = repair(prefix.with_suffix(suffix))
        assert fixed.name == f"run.repaired{suffix}"
        back = list(record.read(fixed))
        assert N_FLUSHED <= len(back) <= N_FLUSHED + 5
        assert all(record.events_equal(ev, event(i)) for i, ev in enumerate(back))
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(tmp_path / "run.repaired.rrd")], capture_output=True)
    assert verify.returncode == 0, verify.stderr
    with open(tmp_path / "run.repaired.mcap", "rb") as f:
        assert sum(1 for _ in make_reader(f).iter_messages()) >= N_FLUSHED


def test_a_finished_training_rrd_passes_rerun_verify(tmp_path):
    from radt.record.repair import rerun_cli

    rec = record.open_recorder(tmp_path / "train", write_footer=False)  # as the trainer writes it
    for i in range(6):
        rec.emit(event(i))
    rec.close()
    verify = subprocess.run([rerun_cli(), "rrd", "verify", str(tmp_path / "train.rrd")], capture_output=True)
    assert verify.returncode == 0, verify.stderr
    assert len(list(record.read(tmp_path / "train.rrd"))) == 6
