"""The checkpoints the lab ships: they load, answer for their env, and still do what their card says."""

import json
from pathlib import Path

import pytest

from radt.evaluate import episode_seeds, rollout
from radt.policy import Policy

ROOT = Path(__file__).resolve().parents[1] / "radt" / "checkpoints"


@pytest.mark.parametrize("env", ["fetch", "maze", "cardio"])
def test_shipped_checkpoint_loads_with_its_card_and_evaluation(env, one_torch_thread):
    p = Policy.from_checkpoint(ROOT / env / "model.pt", expect_env=env)
    assert p.spec.name == env
    card = (ROOT / env / "MODEL_CARD.md").read_text()
    result = json.loads((ROOT / env / "eval.json").read_text())
    assert result["env"] == env and f"step {p.step}" in card


@pytest.mark.parametrize(
    "env, setting, min_sr",
    [
        ("fetch", {"box_width": 0.16}, 0.9),
        # maze: the policy that reaches its goals (issue #15), not the slow point of before
        ("maze", {"n_avoid": 1}, 0.6),
    ],
)
def test_shipped_evaluation_is_reproduced_exactly(env, setting, min_sr, one_torch_thread):
    # evaluation seeds are fixed: the 60 episodes of seed 0 in the card's first setting give its numbers
    p = Policy.from_checkpoint(ROOT / env / "model.pt", expect_env=env)
    ro = rollout(p, env, episode_seeds(0, 60), setting)
    card = json.loads((ROOT / env / "eval.json").read_text())["settings"][0]
    assert card["setting"] == setting
    seed0 = card["per_seed"][0]
    assert ro.metrics()["success_rate"] == pytest.approx(seed0["success_rate"])
    assert ro.metrics()["mnc"] == pytest.approx(seed0["mnc"], abs=1e-9)
    assert seed0["success_rate"] >= min_sr
