"""The README's quick-start lines, run as a newcomer would type them (in a scratch folder)."""

from __future__ import annotations

import os
import shlex
from pathlib import Path

import pytest

from lab.cli import main

ROOT = Path(__file__).resolve().parents[1]


def quick_start() -> list[list[str]]:
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- quick-start -->", 1)[1].split("<!-- /quick-start -->", 1)[0]
    lines = [ln.strip() for ln in block.splitlines() if ln.strip()]
    assert lines and all(ln.startswith("radt-lab ") for ln in lines)
    return [shlex.split(ln)[1:] for ln in lines]


@pytest.mark.slow
def test_quick_start_runs_as_written(tmp_path, monkeypatch, capsys):
    os.symlink(ROOT / "configs", tmp_path / "configs")
    monkeypatch.chdir(tmp_path)
    for argv in quick_start():
        assert main(argv) == 0, f"radt-lab {' '.join(argv)}: {capsys.readouterr().err[-2000:]}"
    out = capsys.readouterr().out
    assert "quick" in out and "finished" in out  # `radt-lab runs` lists the run
    assert (tmp_path / "recordings" / "quick" / "eval" / "in_dist-model-no-avoid.json").exists()
