"""benchmarks/run.py: sections kept across --only runs, the summary computed from the figures, errors shown."""

import json
import sys
import types

import pytest

from benchmarks import run as harness


@pytest.fixture
def fake_benches(monkeypatch, tmp_path):
    mod = types.ModuleType("fake_bench")
    calls = {"fast": 0}

    def fast(quick=False):
        calls["fast"] += 1
        return {"speedup": 2.5 + calls["fast"]}

    def slow(quick=False):
        return {"speedup": 1.5}

    def broken(quick=False):
        raise RuntimeError("no device")

    mod.fast, mod.slow, mod.broken = fast, slow, broken
    monkeypatch.setitem(sys.modules, "fake_bench", mod)
    monkeypatch.setattr(
        harness, "BENCHES", {n: ("fake_bench", n, f"{n} thing", ">= 2x") for n in ("fast", "slow", "broken")}
    )
    headline = lambda r: (f"{r['speedup']:.1f}x", r["speedup"] >= 2)  # noqa: E731
    monkeypatch.setattr(harness, "SUMMARY", {n: (f"{n} label", headline) for n in ("fast", "slow", "broken")})
    monkeypatch.setattr(harness, "NOTES", tmp_path / "NOTES.md")
    (tmp_path / "NOTES.md").write_text("Read me.")
    return tmp_path / "B.md"


def test_summary_keeps_sections_not_rerun_and_names_misses_and_failures(fake_benches):
    out = fake_benches
    assert harness.main(["--out", str(out)]) == 0
    first = json.loads(out.with_suffix(".json").read_text())
    assert first["fast"]["result"] == {"speedup": 3.5} and "error" in first["broken"]
    md = out.read_text()
    assert "| fast label | >= 2x | 3.5x | met |" in md
    assert "| slow label | >= 2x | 1.5x | missed |" in md
    assert "| broken label | >= 2x | failed: `RuntimeError: no device` | missed |" in md
    assert "Read me." in md

    assert harness.main(["--only", "fast", "--out", str(out)]) == 0
    again = json.loads(out.with_suffix(".json").read_text())
    assert again["fast"]["result"] == {"speedup": 4.5}  # rerun
    assert again["slow"] == first["slow"]  # kept, with its own stamp and command
    md = out.read_text()
    assert "| fast label | >= 2x | 4.5x | met |" in md and "| slow label | >= 2x | 1.5x | missed |" in md
    assert md.count("## slow") == 1 and "by `python -m benchmarks.run --out" in md

    out.write_text("stale")
    assert harness.main(["--render", "--out", str(out)]) == 0
    assert (
        json.loads(out.with_suffix(".json").read_text()) == again
        and "| fast label | >= 2x | 4.5x | met |" in out.read_text()
    )
