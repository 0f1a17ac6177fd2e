"""The README's quick start, run as a newcomer types it: the block's lines verbatim in a fresh `bash`
(no profile, a PATH without the project's venv), in a scratch folder holding the repository's
configs/ and .venv; and `radt-lab eval --help`, which documents every option with its default."""

from __future__ import annotations

import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def quick_start() -> list[str]:
    """The block's lines as typed (indented code between the quick-start markers)."""
    text = (ROOT / "README.md").read_text()
    block = text.split("<!-- quick-start -->", 1)[1].split("<!-- /quick-start -->", 1)[0]
    return [ln.strip() for ln in block.splitlines() if ln.strip()]


def test_the_quick_start_activates_the_venv_before_its_first_radt_lab_line():
    lines = quick_start()
    first = next(i for i, ln in enumerate(lines) if ln.startswith("radt-lab "))
    assert any(ln.startswith("source .venv/bin/activate") for ln in lines[:first]), lines
    assert all(ln.startswith(("radt-lab ", "source ")) for ln in lines), lines


@pytest.mark.slow
def test_quick_start_runs_as_typed_in_a_fresh_shell(tmp_path):
    bash = shutil.which("bash")
    if bash is None:
        pytest.skip("no bash on this machine")
    if not (ROOT / ".venv" / "bin" / "activate").exists():
        pytest.skip("no .venv here (make test creates it)")
    for name in ("configs", ".venv"):
        os.symlink(ROOT / name, tmp_path / name)
    # a fresh shell: no profile or rc file, nothing of this interpreter's environment but HOME and a bare PATH
    env = {"HOME": str(tmp_path), "PATH": "/usr/local/bin:/usr/bin:/bin", "LANG": "C.UTF-8", "TERM": "dumb"}
    script = "set -e\n" + "\n".join(quick_start()) + "\n"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.monotonic()
    done = subprocess.run(
        [bash, "--noprofile", "--norc", "-c", script],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    wall = time.monotonic() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    # the README states a time: say what this run took, to keep it honest
    print(f"quick start: {wall:.0f} s wall, {cpu:.0f} s CPU", file=sys.stderr)
    assert done.returncode == 0, done.stderr[-3000:]
    assert re.search(r"^quick\s.*finished", done.stdout, re.M), done.stdout[-2000:]  # `radt-lab runs` lists the run
    for f in ("in_dist-model.json", "in_dist-model-no-avoid.json"):
        assert (tmp_path / "recordings" / "quick" / "eval" / f).exists(), f


def test_eval_help_documents_every_option_with_its_default(capsys):
    from lab.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "cmd").choices["eval"]
    with pytest.raises(SystemExit):
        sub.parse_args(["--help"])
    text = " ".join(capsys.readouterr().out.split())
    fmt = sub._get_formatter()
    for action in sub._actions:
        if not action.option_strings or action.dest == "help":
            continue
        assert action.help, f"{action.option_strings[0]} has no help"
        shown = fmt._expand_help(action)  # the option's help as --help prints it
        assert "(default" in shown, f"{action.option_strings[0]}: no default in its help: {shown!r}"
        assert " ".join(shown.split()) in text
