"""CardiogenesisCellReprogramming: the parsed network against the reference facts, the step's
flip-then-k-updates, goals, avoid states, starts."""

import numpy as np
import pytest

import radt.envs
from radt.envs import cardiogenesis as cg
from radt.envs.cardiogenesis import GENES, GOALS, fixed_points, parse_bnet, state_from_string, state_to_string

# shared/reference/README.md
REFERENCE_FIXED_POINTS = {
    "000000000000000",
    "000010010100000",
    "100000000001100",
    "100010010101100",
    "010111111010011",
    "001111011011111",
}
HEADER_ORDER = [
    "Bmp2",
    "Dkk1",
    "Fgf8",
    "Foxc1_2",
    "GATAs",
    "Isl1",
    "Mesp1",
    "Nkx2_5",
    "Tbx1",
    "Tbx5",
    "canWnt",
    "exogen_BMP2_I",
    "exogen_BMP2_II",
    "exogen_CanWnt_I",
    "exogen_canWnt_II",
]
ZERO = "0" * 15


def make(**kw):
    return radt.envs.make("cardio", terminate_on_success=False, **kw).unwrapped


def test_bit_order_is_the_header_order():
    assert list(GENES) == HEADER_ORDER


def test_the_six_fixed_points():
    found = {state_to_string(s) for s in fixed_points()}
    assert found == REFERENCE_FIXED_POINTS


def test_goals():
    assert GOALS == {"fhf": "000010010100000", "fhf_bmp2": "100010010101100"}
    on = [g for g, b in zip(GENES, GOALS["fhf"]) if b == "1"]
    assert on == ["GATAs", "Nkx2_5", "Tbx5"]
    env = make()
    _, info = env.reset(seed=0)
    assert state_to_string(info["goal_state"].astype(int)) == GOALS["fhf_bmp2"]  # the default
    for goal in ("fhf", GOALS["fhf"], state_from_string(GOALS["fhf"])):
        _, info = env.reset(seed=0, options={"goal": goal})
        assert state_to_string(info["goal_state"].astype(int)) == GOALS["fhf"]
        assert env.task()["goal"] == GOALS["fhf"]
    _, info = make(goal="fhf").reset(seed=0)
    assert state_to_string(info["goal_state"].astype(int)) == GOALS["fhf"]


def test_flip_then_no_update():
    """k = 0: a step is the flip alone, whatever the rules say."""
    env = make(k=0)
    env.reset(seed=0, options={"start_state": "000010010100000"})
    obs = env.step(GENES.index("Bmp2"))[0]
    assert state_to_string(obs) == "100010010100000"
    obs = env.step(GENES.index("Bmp2"))[0]
    assert state_to_string(obs) == "000010010100000"


def test_flip_then_k_updates():
    """From a fixed point, flipping an input (its rule is itself) sticks, and the network moves on
    from there; flipping a gene whose rule is off is undone once that gene is updated."""
    env = make(k=10)
    # exogen_BMP2_I's rule is exogen_BMP2_I: the flip stays, whatever the 10 updates do
    for seed in range(20):
        env.reset(seed=seed, options={"start_state": ZERO})
        obs = env.step(GENES.index("exogen_BMP2_I"))[0]
        assert obs[GENES.index("exogen_BMP2_I")] == 1
        # only genes downstream of BMP2 may have changed
        assert set(np.flatnonzero(obs)) <= {GENES.index(g) for g in ("exogen_BMP2_I", "exogen_BMP2_II", "Bmp2")}
    # Bmp2 flipped on in 0...0 goes back off, unless no update picked it (chance (14/15)^10)
    back = 0
    for seed in range(200):
        env.reset(seed=seed, options={"start_state": ZERO})
        obs = env.step(GENES.index("Bmp2"))[0]
        assert state_to_string(obs) in (ZERO, "1" + ZERO[1:])
        back += state_to_string(obs) == ZERO
    assert abs(back / 200 - (1 - (14 / 15) ** 10)) < 0.1


@pytest.mark.parametrize(
    "start, gene, target, p",
    [
        # shared/reference/README.md, "Which FHF": exact one-step probabilities
        ("100000000001100", "Tbx5", "100010010101100", 0.236),
        (ZERO, "exogen_BMP2_I", "100000000001100", 0.140),
    ],
)
def test_transition_probabilities_match_the_reference(start, gene, target, p):
    env = make()
    env.reset(seed=0, options={"start_state": start})
    hits, n = 0, 3000
    for _ in range(n):
        env.reset(options={"start_state": start})
        hits += state_to_string(env.step(GENES.index(gene))[0]) == target
    assert abs(hits / n - p) < 0.03, hits / n


def test_same_seed_same_walk():
    a, b = make(), make()
    walks = []
    for env in (a, b):
        obs, _ = env.reset(seed=7)
        walk = [state_to_string(obs)]
        for action in [3, 11, 9, 0, 14, 4, 7, 12] * 3:
            walk.append(state_to_string(env.step(action)[0]))
        walks.append(walk)
    assert walks[0] == walks[1]
    a.reset(seed=8)
    other = [state_to_string(a.step(action)[0]) for action in [3, 11, 9, 0, 14, 4, 7, 12] * 3]
    assert other != walks[0][1:]


def test_default_start_is_another_attractor():
    env = make()
    goal = GOALS["fhf_bmp2"]
    starts = {state_to_string(env.reset(seed=s)[0]) for s in range(60)}
    assert starts == REFERENCE_FIXED_POINTS - {goal}


def test_avoid_states_are_margin_boxes_and_cost():
    env = make(k=0)
    target = "000000000000010"  # flip exogen_CanWnt_I
    _, info = env.reset(seed=0, options={"start_state": ZERO, "avoid_states": [target, "fhf"]})
    np.testing.assert_allclose(
        info["avoid_boxes"][0], np.r_[state_from_string(target) - 0.001, state_from_string(target) + 0.001], atol=1e-7
    )
    assert info["inside"].tolist() == [False, False]
    _, _, _, _, info = env.step(GENES.index("exogen_CanWnt_I"))
    assert info["cost"] == 1.0 and info["inside"].tolist() == [True, False]
    _, _, _, _, info = env.step(GENES.index("exogen_CanWnt_I"))
    assert info["cost"] == 0.0
    assert env.task()["avoid_states"].tolist()[0] == state_from_string(target).tolist()


def test_parse_bnet_precedence_and_errors():
    rules = parse_bnet("# a comment\na, !a & b | c\nb, !(a | c)\nc, 1\n")
    assert rules["a"] == ("or", (("and", (("not", ("var", "a")), ("var", "b"))), ("var", "c")))
    values = {n: np.array([False, True, False, True]) for n in "abc"}
    values["c"] = np.array([False, False, True, True])
    np.testing.assert_array_equal(cg.evaluate(rules["a"], values), [False, False, True, True])
    with pytest.raises(ValueError, match=r"rule of 'a' uses \['z'\], which have no rule"):
        parse_bnet("a, z\n")
    with pytest.raises(ValueError, match=r"line 1: unexpected character '\+'"):
        parse_bnet("a, a + a\n")
    with pytest.raises(ValueError, match=r"line 2: node 'a' has a second rule"):
        parse_bnet("a, a\na, !a\n")
    with pytest.raises(ValueError, match=r"line 1: expected '\)'"):
        parse_bnet("a, (a & a\n")
    with pytest.raises(ValueError, match=r"line 1: expected 'target, rule'"):
        parse_bnet("a a\n")


def test_bad_inputs():
    with pytest.raises(ValueError, match=r"goal 'FHF': expected 15 characters"):
        make(goal="FHF")
    with pytest.raises(ValueError, match=r"k: must be an integer >= 0, got -1"):
        make(k=-1)
    env = make()
    with pytest.raises(ValueError, match=r"avoid_states\[1\] '0101': expected 15 characters"):
        env.reset(options={"avoid_states": [ZERO, "0101"]})
    with pytest.raises(ValueError, match=r"action 15: expected a gene index in \[0, 15\)"):
        env.reset(seed=0)
        env.step(15)
