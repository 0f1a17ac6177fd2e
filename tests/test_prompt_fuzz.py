"""The prompt validator (radt.policy.check_prompt) under 3,000 seeded random prompts, good and hostile:
every prompt is either refused with an error naming its field, or gives finite actions."""

from __future__ import annotations

import numpy as np
import pytest

from radt.boxes import BoxError
from radt.envs import spec as env_spec
from radt.policy import Policy, PromptError, check_prompt

from test_policy import tiny_model

pytestmark = pytest.mark.usefixtures("one_torch_thread")

HOSTILE = (np.nan, np.inf, -np.inf, 1e30, -1e30, 1e308, 1e6)


def random_prompt(sp, rng):
    """A prompt from the env's bounds, with one hostile change in about half of them."""
    B, N, d = int(rng.integers(1, 4)), int(rng.integers(0, 4)), sp.state_dim
    goal = rng.uniform(sp.state_low, sp.state_high, (B, d))
    c = rng.uniform(sp.state_low, sp.state_high, (B, N, d))
    w = rng.uniform(0, 0.3, (B, N, d)) * (sp.state_high - sp.state_low)
    boxes = np.concatenate([c - w / 2, c + w / 2], -1)
    z = rng.integers(0, 2)
    what = rng.integers(0, 8)
    if what == 1:
        goal[rng.integers(B), rng.integers(d)] = rng.choice(HOSTILE)
    elif what == 2 and N:
        boxes[rng.integers(B), rng.integers(N), rng.integers(2 * d)] = rng.choice(HOSTILE)
    elif what == 3:
        z = rng.choice([0.5, -1, 2, 1e30, np.nan, 0.999])
    elif what == 4 and N:  # lower above upper
        b, j = rng.integers(B), rng.integers(N)
        boxes[b, j] = np.concatenate([boxes[b, j, d:], boxes[b, j, :d]]) + 1e-3
    return goal, boxes, np.ones((B, N), bool), z


@pytest.mark.parametrize("env", ["fetch", "cardio"])
def test_every_prompt_is_refused_by_name_or_gives_finite_actions(env):
    sp = env_spec(env)
    policy = Policy(tiny_model(env), sp, {})
    rng = np.random.default_rng(1234)
    refused = 0
    for _ in range(1500):  # 3,000 prompts over the two envs
        goal, boxes, mask, z = random_prompt(sp, rng)
        try:
            check_prompt(sp, goal, boxes, mask, z)
        except (PromptError, BoxError) as e:
            refused += 1
            assert str(e).split(":")[0].split("[")[0] in ("goal", "boxes", "z"), str(e)
            with pytest.raises((PromptError, BoxError)):
                policy.reset(goal, boxes, mask, z)
            continue
        policy.reset(goal, boxes, mask, z)
        states = rng.uniform(sp.state_low, sp.state_high, (goal.shape[0], sp.state_dim)).astype(np.float32)
        assert np.isfinite(policy.act(states)).all()
    assert 300 < refused < 1200  # both kinds were exercised


def test_named_errors():
    sp = env_spec("fetch")
    g = np.zeros((1, 10)) + sp.state_low
    with pytest.raises(PromptError, match="z: .* got 0.5"):
        check_prompt(sp, g, z=0.5)
    with pytest.raises(PromptError, match="z: .* got 1e\\+30"):
        check_prompt(sp, g, z=1e30)
    bad = g.copy()
    bad[0, 2] = 1e30
    with pytest.raises(PromptError, match=r"goal\[0, 2\] = 1e\+30: outside"):
        check_prompt(sp, bad)
    with pytest.raises(PromptError, match="goal: every value must be finite"):
        check_prompt(sp, g * np.nan)


def test_hostile_dtypes_and_shapes_are_refused_by_name_never_changed_silently():
    """#28.4: complex, datetime, timedelta, object, string and ragged fields, wrong shapes and z values
    such as 0.999 or 1+1j: each refused with radt's error naming the field, or taken unchanged
    (scripts/prompt_fuzz_probe.py runs the same with 10,000)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))
    import prompt_fuzz_probe

    r = prompt_fuzz_probe.run(900, seed=7)
    assert r["silent change"] == 0 and r["raw error"] == 0, r["examples"]
    assert r["accepted"] > 200 and r["refused"] > 200  # both kinds were exercised


@pytest.mark.parametrize(
    "field,value,says",
    [
        ("boxes", [[[0.0] * 20, [0.0] * 19]], "boxes: expected .* ragged"),
        ("goal", np.zeros((1, 10), complex), "goal: .* complex"),
        ("goal", np.full((1, 10), "2026-01-01", "datetime64[D]"), "goal: .* datetime"),
        ("goal", np.zeros((1, 10)).astype(str), "goal: .* string"),
        ("z", 1 + 1j, "z: .* complex"),
        ("z", "1", "z: .* string"),
        ("z", 0.999, "z: .* got 0.999"),
    ],
)
def test_each_bad_field_is_named(field, value, says):
    sp = env_spec("fetch")
    p = {"goal": np.zeros((1, 10)) + sp.state_low, "boxes": None, "z": 1}
    p[field] = value
    with pytest.raises(PromptError, match=says):
        check_prompt(sp, p["goal"], p["boxes"], None, p["z"])


def test_rollout_checks_z_before_a_policy_that_never_reads_it():
    """A baseline's reset ignores z: evaluate.rollout's own check refuses 0.5 before any env step."""
    from radt.evaluate import rollout

    class IgnoresZ:
        def reset(self, goal, boxes, box_mask=None, z=1):
            raise AssertionError("reset reached with a bad z")

    for z in (0.5, 1.5, "1", np.array([1, 0, 1])):
        with pytest.raises(PromptError, match="z"):
            rollout(IgnoresZ(), "maze", [0, 1], z=z, envs=[object(), object()])


def test_a_recorded_prompt_keeps_its_z_or_refuses_it():
    from radt.record import Prompt

    for z in (0.5, 0.999, "1", 1 + 1j, None):
        with pytest.raises(ValueError, match="Prompt.z"):
            Prompt(episode=0, env="maze", goal=np.zeros(4), avoid_boxes=np.zeros((0, 8)), z=z)
    assert Prompt(episode=0, env="maze", goal=np.zeros(4), avoid_boxes=np.zeros((0, 8)), z=np.int64(0)).z == 0
