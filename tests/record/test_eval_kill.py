"""`radt-lab eval --record` killed with SIGKILL at random points: every episode finished before the kill
reads back from both files, and after `radt-lab repair` too (the probe: python tests/record/eval_kill.py)."""

import pytest
from eval_kill import probe


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_killed_eval_keeps_every_finished_episode(tmp_path):
    head, *rows = probe(tmp_path, kills=3, seed=1)
    assert head["reference_episodes"] == 15
    # the problems in full (a row's repr is cut short in pytest's report)
    assert all(not r["problems"] for r in rows), [(r["delay"], r["batches_done"], r["problems"]) for r in rows]
    # the kills landed where they test something: at least one after a finished batch
    assert any(r["episodes_finished"] for r in rows), rows
