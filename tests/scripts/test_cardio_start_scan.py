"""scripts/cardio_start_scan.py: the visitation protocol from data states, candidates with their optimum."""

import json
from pathlib import Path

import pytest
from script_module import load_script

ROOT = Path(__file__).resolve().parents[2]
CKPT = ROOT / "radt" / "checkpoints" / "cardio" / "model.pt"


def _script():
    return load_script("cardio_start_scan")


@pytest.fixture(scope="module")
def tiny_cardio(tmp_path_factory):
    from radt.data.collect import collect

    return collect("cardio", steps=600, out=tmp_path_factory.mktemp("data") / "cardio", workers=1, progress=False)


def test_starts_are_distinct_data_states_never_the_left_out(tiny_cardio):
    from radt.evaluate import cardio_starts

    attractors = cardio_starts("attractors")
    got = _script().data_starts(tiny_cardio, 10, seed=3, leave_out=attractors)
    names = [s for s, _ in got]
    assert len(set(names)) == len(names) == 10 and not set(names) & set(attractors)
    seen = {"".join(str(int(b)) for b in row > 0.5) for row in tiny_cardio.valid_states()}
    assert set(names) <= seen and all(c >= 1 for _, c in got)
    assert got == _script().data_starts(tiny_cardio, 10, seed=3, leave_out=attractors)  # the seed fixes the draw


@pytest.mark.skipif(not CKPT.exists(), reason="no shipped cardio checkpoint")
def test_every_pair_is_reported_and_candidates_get_the_optimum(tiny_cardio, tmp_path, capsys, one_torch_thread):
    out = tmp_path / "scan.json"
    argv = [str(CKPT), "--data", str(tiny_cardio.meta["path"]), "--starts", "2", "--episodes", "3", "--share", "0"]
    assert _script().main(argv + ["--json", str(out)]) == 0
    r = json.loads(out.read_text())
    from radt.evaluate import cardio_starts

    drawn = _script().data_starts(tiny_cardio, 2, 0, leave_out=cardio_starts("attractors"))
    assert {p["start"] for p in r["pairs"]} == {s for s, _ in drawn}
    for p in r["pairs"]:
        assert {"no_avoid", "avoid", "avoid_z0"} <= set(p) and p["goal"] in ("fhf", "fhf_bmp2")
        if p["avoid_state"] != p["start"]:  # share 0: every pair with an intermediate state is a candidate
            assert 0.0 <= p["optimum"]["reach_avoid"] <= 1.0
    assert "pass one state in >= 0%" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="no dataset folder"):
        _script().main([str(CKPT), "--data", str(tmp_path / "none")])
