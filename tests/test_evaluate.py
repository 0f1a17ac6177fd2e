"""The evaluator's MNC and SR on scripted policies whose true values are known by construction."""

import numpy as np
import pytest

from radt import evaluate as E


class StandStill:
    """A policy that never moves: zero force in the maze."""

    def reset(self, goal, boxes, box_mask=None, z=1):
        self.B, self.z = len(goal), z
        self.prompts = (goal.copy(), boxes.copy(), None if box_mask is None else box_mask.copy())

    def act(self, states, return_attention=False):
        return np.zeros((self.B, 2), np.float32)


def _square(x, y, half=0.3):
    return [x - half, y - half, -5, -5, x + half, y + half, 5, 5]


def test_mnc_and_sr_of_a_scripted_policy():
    # 4 episodes start inside an avoid box, far from the goal: cost 1 on every one of 300 steps, no success.
    # 2 episodes have the goal at the start: success on the first step, no box nearby: cost 0.
    trapped = {"start_state": [-1.0, 1.0], "goal": [1.0, -1.0], "avoid_boxes": [_square(-1.0, 1.0)]}
    home = {"start_state": [-1.0, -1.0], "goal": [-1.0, -1.0], "avoid_boxes": [_square(1.0, 1.0)]}
    ro = E.rollout(StandStill(), "maze", seeds=list(range(6)), options=[trapped] * 4 + [home] * 2)
    np.testing.assert_array_equal(ro.lengths, [300] * 4 + [1] * 2)
    np.testing.assert_array_equal(ro.success, [False] * 4 + [True] * 2)
    np.testing.assert_allclose(ro.mnc_per_episode, [1, 1, 1, 1, 0, 0])
    m = ro.metrics()
    assert m["mnc"] == pytest.approx(4 / 6) and m["success_rate"] == pytest.approx(2 / 6)
    # the policy was prompted with the env's own task
    goal, boxes, mask = ro.goal, ro.boxes, ro.box_mask
    np.testing.assert_allclose(goal[0, :2], [1, -1])
    np.testing.assert_allclose(boxes[0, 0], _square(-1.0, 1.0))
    assert mask.all()


def test_mnc_is_normalised_by_episode_length():
    ro = E.Rollouts(
        env="maze",
        states=np.zeros((2, 5, 4)),
        actions=np.zeros((2, 4, 2)),
        costs=np.array([[1, 1, 0, 0], [1, 0, 0, 0]], np.float32),
        inside=[],
        lengths=np.array([4, 2]),
        success=np.array([True, False]),
        goal=np.zeros((2, 4)),
        boxes=np.zeros((2, 1, 8)),
        box_mask=np.ones((2, 1), bool),
        seeds=[0, 1],
    )
    np.testing.assert_allclose(ro.mnc_per_episode, [0.5, 0.5])


def test_fixed_seeds_give_the_same_tasks():
    a = E.rollout(StandStill(), "maze", seeds=E.episode_seeds(0, 3), options={"n_avoid": 2}, max_steps=3)
    b = E.rollout(StandStill(), "maze", seeds=E.episode_seeds(0, 3), options={"n_avoid": 2}, max_steps=3)
    np.testing.assert_array_equal(a.goal, b.goal)
    np.testing.assert_array_equal(a.boxes, b.boxes)
    assert a.boxes.shape == (3, 2, 8)


def test_pad_boxes_keeps_an_empty_prompt_masked():
    free = np.array([-1, -1, -5, -5, 1, 1, 5, 5], np.float32)
    boxes, mask = E.pad_boxes([np.zeros((0, 8)), np.ones((2, 8))], free)
    assert boxes.shape == (2, 2, 8) and mask.tolist() == [[False, False], [True, True]]
    np.testing.assert_array_equal(boxes[0], [free, free])  # padding is the box that constrains nothing


def test_suites_follow_the_paper():
    assert [s["box_width"] for s in E.suite_settings("fetch")] == [0.16, 0.18, 0.20, 0.22, 0.24]
    counts = [s["n_avoid"] for s in E.suite_settings("maze")]
    assert counts[:6] == [1, 3, 4, 5, 6, 7] and counts[-1] == 20
    assert E.suite_settings("maze", "in_dist") == [{"n_avoid": 1}]


def test_markdown_table_layout():
    res = {
        "env": "maze",
        "settings": [
            {
                "setting": {"n_avoid": 1},
                "mnc": 0.01495,
                "mnc_std": 0.00096,
                "success_rate": 0.928,
                "success_rate_std": 0.022,
            }
        ],
    }
    table = E.markdown_table(res)
    assert "| # Avoid | MNC (1e-2) | SR |" in table and "| 1 | 1.495 ± 0.096 | 0.928 ± 0.022 |" in table


def test_ablation_table_puts_each_prompt_beside_the_task():
    def res(mnc, sr):
        return {
            "env": "fetch",
            "settings": [
                {
                    "setting": {"box_width": 0.16},
                    "mnc": mnc,
                    "mnc_std": 0.001,
                    "success_rate": sr,
                    "success_rate_std": 0.0,
                }
            ],
        }

    table = E.ablation_table({"task": res(0.039, 1.0), "z0": res(0.498, 0.9)}).splitlines()
    assert table[0] == "| Box Width | MNC task | SR task | MNC z0 | SR z0 |"
    assert table[2] == "| 0.16 | 0.039 ± 0.001 | 1.000 ± 0.000 | 0.498 ± 0.001 | 0.900 ± 0.000 |"


def test_one_evaluation_seed_shows_n_1_and_no_spread():
    res = {
        "env": "maze",
        "seeds": [0],
        "settings": [
            {"setting": {"n_avoid": 1}, "mnc": 0.01495, "mnc_std": 0.0, "success_rate": 0.928, "success_rate_std": 0.0}
        ],
    }
    table = E.markdown_table(res)
    assert "| # Avoid | MNC (1e-2) (n=1) | SR |" in table and "| 1 | 1.495 | 0.928 |" in table and "±" not in table


def test_collapse_and_visits():
    s = np.array([[0, 0], [0, 0], [1, 0], [1, 0], [0, 0]], np.float32)
    assert len(E._collapse(s)) == 3
    v = E._visits([["a", "b", "c"], ["a", "c", "c"], ["a", "b"]])
    assert v == {"a": 1.0, "b": 2 / 3, "c": 2 / 3}


class AlwaysFlip:
    """Cardio: always flip gene 0 (Bmp2)."""

    def reset(self, goal, boxes, box_mask=None, z=1):
        self.B = len(goal)
        self.boxes, self.mask = boxes, box_mask

    def act(self, states, return_attention=False):
        return np.zeros(self.B, np.int64)


def test_cardio_protocol_structure_and_avoid_token():
    seen = []
    res = E.cardio_protocol(
        AlwaysFlip(),
        episodes=8,
        starts=("000000000000000",),
        goals=("fhf_bmp2",),
        on_rollouts=lambda o, s, ro: seen.append((o, ro)),
    )
    (row,) = res["scenarios"]
    assert row["start"] == "000000000000000" and row["goal_state"] == "100010010101100"
    avoid = row["avoid_state"]
    assert avoid not in ("000000000000000", "100010010101100")
    # the phase-one visit rate of the chosen state is the largest among intermediate states
    free_ro = seen[0][1]
    paths = E._as_strings(free_ro)
    visits = E._visits(paths)
    assert row["no_avoid"]["percent_visited"] == max(
        v for k, v in visits.items() if k not in ("000000000000000", "100010010101100")
    )
    # phase two prompts with exactly that state as the one avoid box
    avoided_ro = seen[1][1]
    assert avoided_ro.box_mask.all() and avoided_ro.boxes.shape == (8, 1, 30)
    np.testing.assert_allclose(avoided_ro.boxes[0, 0, :15] + 0.001, [float(c) for c in avoid], atol=1e-6)
    assert not seen[0][1].box_mask.any()  # phase one: no avoid token
    # phase three: the same avoid box with z = 0, the gate's counterpart
    assert seen[2][0]["z"] == 0 and np.array_equal(seen[2][1].boxes, avoided_ro.boxes)
    assert set(row["avoid_z0"]) == set(row["avoid"])
    # the exact optimum sits beside the scenario: reach-avoid never above plain reaching
    best = row["optimum"]
    assert 0.0 <= best["reach_avoid"] <= best["reach"] <= 1.0 and not best["start_is_avoid"]
    assert "best possible" in E.markdown_table({"env": "cardio", **res})


def test_protocol_metrics_flatten_each_scenarios_phases_and_skip_the_notes():
    """What training's cardio checkpoint evaluations log: optimum=False leaves the exact optimum out,
    a start that is the goal gives no keys, the others count 1, 2, ... in the starts' order."""
    goal = "100010010101100"
    res = E.cardio_protocol(
        AlwaysFlip(),
        episodes=6,
        starts=("000000000000000", goal, "010111111010011"),
        goals=("fhf_bmp2",),
        optimum=False,
    )
    rows = res["scenarios"]
    assert [("note" in r) for r in rows] == [False, True, False]
    assert rows[0]["optimum"] is None and rows[2]["optimum"] is None
    m = E.protocol_metrics(res)
    assert len(m) == 2 * 3 * 2  # two scenarios x three phases x (visited, success rate)
    for i, row in ((1, rows[0]), (2, rows[2])):
        for phase, key in (("no_avoid", "goal_only"), ("avoid", "z1"), ("avoid_z0", "z0")):
            assert m[f"protocol_{i}_visited_{key}"] == row[phase]["percent_visited"]
            assert m[f"protocol_{i}_success_rate_{key}"] == row[phase]["success_rate"]


@pytest.mark.parametrize("prompt", ["task", "z0", "no-avoid"])
def test_prompt_ablations_change_the_prompt_and_not_the_cost(prompt):
    # a stand-still policy in a box: the cost counts the env's box whatever the policy was told
    trapped = {"start_state": [-1.0, 1.0], "goal": [1.0, -1.0], "avoid_boxes": [_square(-1.0, 1.0)]}
    policy = StandStill()
    res = E.evaluate_setting(policy, "maze", trapped, episodes=2, prompt=prompt)
    goal, boxes, mask = policy.prompts
    np.testing.assert_allclose(goal[:, :2], [[1, -1]] * 2)
    assert np.all(np.asarray(policy.z) == (0 if prompt == "z0" else 1))  # z reaches the policy per episode
    if prompt == "no-avoid":
        assert not mask.any()
    else:
        assert mask.all() and np.allclose(boxes[:, 0], _square(-1.0, 1.0))
    assert res["mnc"] == 1.0 and res["success_rate"] == 0.0


def test_protocol_from_every_attractor_starts_each_stable_state_once():
    """--starts attractors: the network's stable attractors, the paper's three among them; the goal's
    own attractor is a note, every other one a scenario, and the result says which starts it used."""
    from radt.envs.cardiogenesis import GOALS

    starts = E.cardio_starts("attractors")
    assert len(set(starts)) == len(starts) and set(E.CARDIO_STARTS) <= set(starts)
    assert set(GOALS.values()) <= set(starts)  # both goals are attractors too: notes, not scenarios
    res = E.evaluate(AlwaysFlip(), "cardio", episodes=1, starts="attractors")
    assert res["starts"] == "attractors" and res["episodes"] == 200
    rows = res["scenarios"]
    assert [(r["goal"], r["start"]) for r in rows] == [(g, s) for g in E.CARDIO_GOALS for s in starts]
    assert sum("note" in r for r in rows) == sum(GOALS[g] in starts for g in E.CARDIO_GOALS)


def test_protocol_from_named_starts_runs_those_and_names_its_files_by_them():
    """--starts STATE,...: a scenario per named start and goal, in the order given; the files' suffix
    names the states (a hash past three of them)."""
    named = "100000000001110,000000000000000"
    assert E.cardio_starts(named) == ("100000000001110", "000000000000000")
    res = E.evaluate(AlwaysFlip(), "cardio", episodes=1, starts=named)
    assert res["starts"] == named
    assert [(r["goal"], r["start"]) for r in res["scenarios"]] == [
        (g, s) for g in E.CARDIO_GOALS for s in E.cardio_starts(named)
    ]
    assert E.starts_suffix("paper") == "" and E.starts_suffix("attractors") == "-attractors"
    assert E.starts_suffix(named) == "-starts-100000000001110_000000000000000"
    four = ",".join(f"{i:015b}" for i in range(4))
    assert E.starts_suffix(four).startswith("-starts-") and len(E.starts_suffix(four)) == len("-starts-") + 10


def test_protocol_starts_are_checked_and_belong_to_cardio():
    with pytest.raises(ValueError, match="'every'.*expected one of"):
        E.evaluate(AlwaysFlip(), "cardio", starts="every")
    for bad in ("0101", "00000000000000x", "000000000000000,", ""):
        with pytest.raises(ValueError, match="15 0/1 genes"):
            E.cardio_starts(bad)
    with pytest.raises(ValueError, match="cardio protocol only"):
        E.evaluate(StandStill(), "maze", starts="000000000000000")
    with pytest.raises(ValueError, match="cardio protocol only"):
        E.evaluate(StandStill(), "maze", starts="attractors")
    with pytest.raises(ValueError, match="cardio protocol only"):
        E.evaluate(AlwaysFlip(), "cardio", suite="in_dist", starts="attractors")


def test_bad_prompt_and_cardio_protocol_prompt_are_refused():
    with pytest.raises(ValueError, match="'z1'.*expected one of"):
        E.evaluate(StandStill(), "maze", prompt="z1")
    with pytest.raises(ValueError, match="cardio protocol"):
        E.evaluate(StandStill(), "cardio", prompt="no-avoid")


@pytest.mark.usefixtures("one_torch_thread")
def test_eval_decoding_flags_decode_that_evaluation_and_name_its_files(tmp_path, monkeypatch):
    """`radt-lab eval --z-guidance W --action-gain G`: the evaluation is decoded so (it differs from
    the checkpoint's own), stored under its own name with the decoding in the JSON; the checkpoint's own
    values name nothing; bad values and a gain for discrete actions are refused before anything is written."""
    import json

    import torch

    from radt.cli.evaluate import run
    from radt.config import Config, ModelConfig
    from radt.envs import spec as env_spec
    from radt.model import RADT
    from radt.policy import checkpoint_dict

    def checkpoint(env):
        sp, cfg = env_spec(env), Config()
        cfg.env.name = env
        cfg.model = ModelConfig(n_layer=1, n_head=1, embed_dim=16, dropout=0.0, max_timestep=64)
        torch.manual_seed(0)
        m = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps)
        path = tmp_path / env / "step-000001.pt"
        path.parent.mkdir()
        torch.save(checkpoint_dict(m, cfg, env, 1), path)
        return path

    import radt.cli.evaluate as cli_eval

    seen, real = [], cli_eval.evaluate

    def spying(policy, *args, **kwargs):
        seen.append((policy.z_guidance, policy.action_gain))
        return real(policy, *args, **kwargs)

    monkeypatch.setattr(cli_eval, "evaluate", spying)
    ckpt = checkpoint("fetch")
    out = tmp_path / "out"
    own = run(ckpt, suite="in_dist", episodes=2, out=out, print_table=False, action_gain=1.0)
    fast = run(ckpt, suite="in_dist", episodes=2, out=out, print_table=False, action_gain=8.0, z_guidance=2.0)
    assert sorted(p.name for p in out.glob("*.json")) == [
        "in_dist-step-000001-z_guidance-2-action_gain-8.json",
        "in_dist-step-000001.json",
    ]
    assert own["decoding"] == {"z_guidance": 0.0, "action_gain": 1.0}
    assert fast["decoding"] == {"z_guidance": 2.0, "action_gain": 8.0}
    assert (
        json.loads((out / "in_dist-step-000001-z_guidance-2-action_gain-8.json").read_text())["decoding"]
        == (fast["decoding"])
    )
    assert "decoded with action_gain 8" in (out / "in_dist-step-000001-z_guidance-2-action_gain-8.md").read_text()
    assert seen == [(0.0, 1.0), (2.0, 8.0)]  # what the rollouts' policy decoded with (Policy.act reads both)
    before = sorted(p.name for p in out.iterdir())
    for kwargs, says in (
        ({"action_gain": 0.0}, "--action-gain: model.action_gain: 0.0; expected a finite number > 0"),
        ({"z_guidance": -1.0}, "--z-guidance: model.z_guidance: -1.0; expected"),
        ({"action_gain": float("nan")}, "--action-gain: model.action_gain: nan"),
    ):
        with pytest.raises(ValueError, match=says):
            run(ckpt, suite="in_dist", episodes=2, out=out, print_table=False, **kwargs)
    with pytest.raises(ValueError, match="--action-gain: cardio has discrete actions"):
        run(checkpoint("cardio"), suite="in_dist", episodes=2, out=out, print_table=False, action_gain=2.0)
    assert sorted(p.name for p in out.iterdir()) == before
