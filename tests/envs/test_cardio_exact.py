"""The exact reach-avoid optimum over the cardiogenesis network, checked against the env itself."""

import numpy as np

import pytest

from radt.envs.cardiogenesis import (
    ALL_STATES,
    GOALS,
    CardiogenesisEnv,
    next_state_distribution,
    reach_avoid_optimum,
    state_to_index,
    state_to_string,
    steps_to,
)

START = "000000000000000"


def test_one_step_optimum_matches_sampled_env_steps():
    goal = GOALS["fhf"]
    exact = reach_avoid_optimum(START, goal, horizon=1)["reach_by_step"][0]
    env = CardiogenesisEnv(goal="fhf")
    rng_hits = []
    for a in range(15):  # the best single flip, sampled: each flip's chance to land on the goal
        hits = 0
        for ep in range(400):
            env.reset(seed=ep * 15 + a, options={"start_state": START})
            hits += env.step(a)[2]
        rng_hits.append(hits / 400)
    assert abs(max(rng_hits) - exact) < 0.06, (max(rng_hits), exact)


def test_next_state_distribution_matches_sampled_env_steps():
    """The exact one-step distribution against 2,000 env steps of the same flip from the same start."""
    env = CardiogenesisEnv(goal="fhf", terminate_on_success=False)
    for a in (4, 11):
        p = next_state_distribution(START, a)
        assert p.shape == (len(ALL_STATES),) and abs(p.sum() - 1) < 1e-9 and (p >= 0).all()
        counts = np.zeros(len(ALL_STATES))
        for ep in range(2000):
            env.reset(seed=ep, options={"start_state": START})
            counts[state_to_index(env.step(a)[0])] += 1
        top = np.argsort(-p)[:3]
        np.testing.assert_allclose(counts[top] / 2000, p[top], atol=0.04)
        assert counts[p == 0].sum() == 0  # no sampled step lands where the exact one says it cannot
    with pytest.raises(ValueError, match="gene index"):
        next_state_distribution(START, 15)


def test_avoiding_never_beats_reaching_and_more_steps_never_hurt():
    r = reach_avoid_optimum(START, GOALS["fhf_bmp2"], ["000000000001000"], horizon=12)
    free, avoid = np.array(r["reach_by_step"]), np.array(r["reach_avoid_by_step"])
    assert np.all(avoid <= free + 1e-12)
    assert np.all(np.diff(free) >= -1e-12) and np.all(np.diff(avoid) >= -1e-12)
    assert steps_to(r["reach_by_step"], 0.9) <= steps_to(r["reach_avoid_by_step"], 0.9)


def test_no_way_around_when_every_other_state_is_avoided():
    goal = GOALS["fhf"]
    others = [state_to_string(s) for s in ALL_STATES if state_to_string(s) not in (START, goal)]
    r = reach_avoid_optimum(START, goal, others, horizon=6)
    # only steps straight onto the goal (or back onto the start, to try again) are allowed
    assert r["reach_avoid_by_step"][0] == r["reach_by_step"][0]
    assert r["reach_avoid"] < r["reach"] - 0.1
    assert not r["start_is_avoid"]
    assert reach_avoid_optimum(START, goal, [START], horizon=3)["start_is_avoid"]
