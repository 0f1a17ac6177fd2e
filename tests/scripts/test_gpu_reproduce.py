"""scripts/gpu_reproduce.py, the one-command GPU reproduction, at toy sizes on the CPU."""

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))

import gpu_reproduce  # noqa: E402


@pytest.mark.slow
def test_tiny_run_writes_one_json_with_the_ablations(tmp_path):
    out = tmp_path / "r.json"
    assert (
        gpu_reproduce.main(
            ["--tiny", "--out", str(out), "--data", str(tmp_path / "data"), "--root", str(tmp_path / "runs")]
        )
        == 0
    )
    r = json.loads(out.read_text())
    assert r["collect"]["steps"] >= 1000 and r["train"]["steps"] == 10
    assert set(r["eval"]) == {"task", "z0", "no-avoid"}
    assert [s["setting"]["box_width"] for s in r["eval"]["task"]["settings"]] == [0.16, 0.18, 0.2, 0.22, 0.24]
    assert all("mnc_z0" in e for e in r["train"]["evals"])


@pytest.mark.slow
@pytest.mark.parametrize(
    "env,prompts,z_guidance", [("maze", {"task", "z0", "no-avoid"}, 4.0), ("cardio", {"task"}, 1.0)]
)
def test_tiny_maze_and_cardio_runs_carry_their_recipe_and_decoding(tmp_path, env, prompts, z_guidance):
    from radt.policy import read_checkpoint

    out = tmp_path / "r.json"
    argv = [
        "--env",
        env,
        "--tiny",
        "--out",
        str(out),
        "--data",
        str(tmp_path / "data"),
        "--root",
        str(tmp_path / "runs"),
    ]
    assert gpu_reproduce.main(argv) == 0
    r = json.loads(out.read_text())
    assert r["collect"]["steps"] >= 990 and r["train"]["steps"] == 10 and set(r["eval"]) == prompts  # cardio: 33 x 30
    model = read_checkpoint(Path(r["train"]["run"]) / "model.pt")["config"]["model"]
    assert model["z_guidance"] == z_guidance and model["n_layer"] == 1  # the recipe, then --tiny's sizes
    if env == "maze":
        assert model["action_gain"] == 4.0 and r["eval"]["task"]["settings"][0]["setting"] == {"n_avoid": 1}
    else:
        assert r["eval"]["task"]["scenarios"]  # the visitation protocol, its own ablation
