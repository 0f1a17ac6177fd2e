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
