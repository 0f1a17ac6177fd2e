"""TensorBoard export (radt/tb_events.py): event files written by hand, read back with both CRCs checked
(and by tensorboard's own EventAccumulator where tensorboard is installed)."""

import json

import pytest

from lab import cli
from radt import tb_events
from run_factory import make_run


def test_crc32c_known_values():
    assert tb_events.crc32c(b"") == 0
    assert tb_events.crc32c(b"123456789") == 0xE3069283  # the CRC-32C check value
    assert tb_events.crc32c(bytes(32)) == 0x8A9136AA  # RFC 3720's 32 zero bytes


def test_export_round_trips_the_runs_scalars(tmp_path):
    run = make_run(tmp_path / "runs", "a", steps=(10, 20), ablations=True)
    with open(run / "metrics.jsonl", "a") as f:  # a step a resume redid: its latest line wins
        f.write(json.dumps({"kind": "train", "step": 20, "loss": 7.0, "wall_time": 99.0}) + "\n")
    (path,) = tb_events.export_runs([run], tmp_path / "tb")
    assert path.parent == tmp_path / "tb" / "a" and "tfevents" in path.name
    events = tb_events.read_events(path)
    assert events[0]["file_version"] == "brain.Event:2" and events[0]["scalars"] == {}
    scalars = {(e["step"], tag): v for e in events[1:] for tag, v in e["scalars"].items()}
    assert scalars[(10, "train/loss")] == pytest.approx(0.1)
    assert scalars[(20, "train/loss")] == 7.0 and (20, "train/lr") not in scalars
    assert scalars[(10, "eval/mnc")] == pytest.approx(0.05) and scalars[(20, "eval/success_rate")] == pytest.approx(0.52)
    assert scalars[(20, "eval/mnc_z0")] == pytest.approx(0.23)
    # wall times: the run's start plus the train line's wall_time; eval lines take their train line's
    by_step = {(e["step"], next(iter(e["scalars"])).split("/")[0]): e["wall_time"] for e in events[1:]}
    start = events[0]["wall_time"]
    assert by_step[(10, "train")] == pytest.approx(start + 12.5 * 10 / 20)
    assert by_step[(20, "eval")] == by_step[(20, "train")] == pytest.approx(start + 99.0)
    # exporting again rewrites the same file
    assert tb_events.export_runs([run], tmp_path / "tb") == [path]
    assert len(list((tmp_path / "tb" / "a").iterdir())) == 1


def test_reader_checks_both_crcs(tmp_path):
    run = make_run(tmp_path, "a")
    path = tb_events.export_run(run, tmp_path / "tb")
    data = bytearray(path.read_bytes())
    first = 16 + int.from_bytes(data[:8], "little")  # the second record starts here
    for where, said in ((first + 13, "data CRC mismatch"), (first + 1, "length CRC mismatch")):
        bad = bytearray(data)
        bad[where] ^= 0x01
        broken = tmp_path / "broken"
        broken.write_bytes(bytes(bad))
        with pytest.raises(tb_events.EventFileError, match=said):
            tb_events.read_events(broken)
    (tmp_path / "cut").write_bytes(bytes(data[:-3]))
    with pytest.raises(tb_events.EventFileError, match="cut short"):
        tb_events.read_events(tmp_path / "cut")


def test_cli_export(tmp_path, capsys):
    make_run(tmp_path, "a")
    make_run(tmp_path, "b", offset=1.0)
    out = tmp_path / "tb"
    assert cli.main(["runs", "export", "a", "b", "--root", str(tmp_path), "--tensorboard", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.count("wrote ") == 2 and f"tensorboard --logdir {out}" in text
    assert sorted(p.name for p in out.iterdir()) == ["a", "b"]
    assert cli.main(["runs", "export", "a", "--root", str(tmp_path)]) == 2
    assert "needs --tensorboard DIR" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert cli.main(["runs", "export", "a", "--root", str(tmp_path), "--tensorboard", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err


def test_tensorboard_reads_the_export(tmp_path):
    accumulator = pytest.importorskip("tensorboard.backend.event_processing.event_accumulator")
    run = make_run(tmp_path, "a", steps=(10, 20))
    path = tb_events.export_run(run, tmp_path / "tb")
    acc = accumulator.EventAccumulator(str(path.parent))
    acc.Reload()
    assert {"train/loss", "eval/mnc", "eval/success_rate"} <= set(acc.Tags()["scalars"])
    assert [(s.step, round(s.value, 4)) for s in acc.Scalars("eval/mnc")] == [(10, 0.05), (20, 0.03)]
