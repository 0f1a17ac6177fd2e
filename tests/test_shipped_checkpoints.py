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


def test_shipped_fetch_evaluation_is_reproduced_exactly(one_torch_thread):
    # evaluation seeds are fixed: the 60 episodes of seed 0 at width 0.16 give the model card's numbers
    p = Policy.from_checkpoint(ROOT / "fetch" / "model.pt", expect_env="fetch")
    ro = rollout(p, "fetch", episode_seeds(0, 60), {"box_width": 0.16})
    card = json.loads((ROOT / "fetch" / "eval.json").read_text())["settings"][0]
    assert card["setting"] == {"box_width": 0.16}
    seed0 = card["per_seed"][0]
    assert ro.metrics()["success_rate"] == pytest.approx(seed0["success_rate"])
    assert ro.metrics()["mnc"] == pytest.approx(seed0["mnc"], abs=1e-9)
    assert seed0["success_rate"] >= 0.9
