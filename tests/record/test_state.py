"""A recording's state (complete, being written, cut off) and `radt-lab repair`'s refusals and keeps."""

import shutil

import numpy as np
import pytest

from radt import record
from radt.record.repair import RepairError, repair
from radt.record.state import COMPLETE, CUT, WRITING, recording_state, state_warning


def _events():
    yield record.RunInfo.current("state-test", {"env": {"name": "maze"}, "seed": 3})
    for ep in range(2):
        T = 5
        yield record.Prompt(
            episode=ep, env="maze", goal=np.ones(4), avoid_boxes=np.zeros((1, 8)), setting={"n_avoid": 1}
        )
        yield record.Rollout(
            episode=ep,
            env="maze",
            states=np.full((T + 1, 4), ep, np.float32),
            actions=np.zeros((T, 2)),
            costs=np.zeros(T),
            inside=np.zeros((T, 1), bool),
            success=True,
        )


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_state_is_writing_then_complete_and_a_snapshot_is_cut(tmp_path, suffix):
    rec = record.open_recorder(tmp_path / "run", sinks=[suffix[1:]], env="maze")
    path = rec.paths[0]
    for ev in _events():
        rec.emit(ev)
    rec.flush()
    assert recording_state(path) == WRITING
    assert "still being written" in state_warning(path)
    # a second writer of the same file is refused, not allowed to interleave its bytes
    with pytest.raises(record.RecordingError, match="another writer"):
        record.open_recorder(path, sinks=[suffix[1:]])
    snapshot = tmp_path / f"snapshot{suffix}"
    shutil.copyfile(path, snapshot)  # what a killed writer leaves: the bytes so far, no lock, no end
    rec.close()
    assert recording_state(path) == COMPLETE and state_warning(path) == ""
    assert recording_state(snapshot) == CUT
    assert f"radt-lab repair {snapshot}" in state_warning(snapshot)
    fixed = repair(snapshot)
    assert recording_state(fixed) == COMPLETE
    back = list(record.read(fixed))
    assert len(back) == 5 and all(record.events_equal(a, b) for a, b in zip(back, _events()))


def test_repair_keeps_the_run_info_of_an_mcap(tmp_path):
    from mcap.reader import make_reader

    rec = record.open_recorder(tmp_path / "run", sinks=["mcap"])
    for ev in _events():
        rec.emit(ev)
    rec.close()
    # a complete file rewritten (the 6/6 lost it), and a cut one
    cut = tmp_path / "cut.mcap"
    data = rec.paths[0].read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    for src in (rec.paths[0], cut):
        fixed = repair(src, tmp_path / f"fixed-{src.name}")
        back = list(record.read(fixed))
        assert isinstance(back[0], record.RunInfo) and back[0].config["seed"] == 3
        with open(fixed, "rb") as f:
            names = [m.name for m in make_reader(f).iter_metadata()]
        assert "radt.RunInfo" in names and "radt.format" in names


@pytest.mark.parametrize("suffix", [".rrd", ".mcap"])
def test_repair_refuses_what_is_not_a_recording(tmp_path, suffix, capsys):
    from lab.cli import main

    junk = tmp_path / f"junk{suffix}"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(RepairError, match="not repaired"):
        repair(junk)
    assert main(["repair", str(junk)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "wrote" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == [junk.name]  # nothing written beside it
    other = tmp_path / "notes.txt"
    other.write_text("x")
    with pytest.raises(RepairError, match="expected a .rrd or .mcap"):
        repair(other)
