"""scripts/paired_ablation.py: every prompt on the same episodes, differences counted per episode."""

import json
from pathlib import Path

import numpy as np
import pytest
from script_module import load_script

ROOT = Path(__file__).resolve().parents[2]
CKPT = ROOT / "radt" / "checkpoints" / "maze" / "model.pt"


def _script():
    return load_script("paired_ablation")


@pytest.mark.skipif(not CKPT.exists(), reason="no shipped maze checkpoint")
def test_prompts_share_their_episodes_and_the_evaluator_agrees(tmp_path, one_torch_thread):
    from radt.evaluate import evaluate_setting
    from radt.policy import Policy

    out = tmp_path / "paired.json"
    assert _script().main([str(CKPT), "--seeds", "0", "--episodes", "3", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["episodes"] == 3
    for other in ("no-avoid", "z0"):
        d = r[f"task_minus_{other}"]
        assert d["lower"] + d["higher"] + d["equal"] == 3
        assert d["mean"] == pytest.approx(r["mnc"]["task"] - r["mnc"][other], abs=1e-12)
    # the same episodes `radt-lab eval` rolls out for seed 0, under each prompt
    policy = Policy.from_checkpoint(CKPT)
    for prompt in ("task", "no-avoid"):
        s = evaluate_setting(policy, "maze", {"n_avoid": 1}, episodes=3, seeds=[0], prompt=prompt)
        assert np.isclose(s["mnc"], r["mnc"][prompt]) and np.isclose(s["success_rate"], r["success_rate"][prompt])


@pytest.mark.skipif(not CKPT.exists(), reason="no shipped maze checkpoint")
def test_z_guidance_decodes_the_avoid_prompts_only(tmp_path, one_torch_thread):
    """--z-guidance W: the task prompt decoded as `radt-lab eval` would with model.z_guidance W; the
    goal-only prompt has no avoid token to flip, so its episodes are the unguided ones."""
    from radt.evaluate import evaluate_setting
    from radt.policy import Policy

    runs = {}
    for w in ("0", "2"):
        out = tmp_path / f"paired-{w}.json"
        assert (
            _script().main([str(CKPT), "--seeds", "0", "--episodes", "3", "--z-guidance", w, "--json", str(out)]) == 0
        )
        runs[w] = json.loads(out.read_text())
    assert runs["2"]["z_guidance"] == 2.0 and runs["0"]["z_guidance"] == 0.0
    assert runs["2"]["per_episode"]["no-avoid"] == runs["0"]["per_episode"]["no-avoid"]
    assert runs["2"]["per_episode"]["task"] != runs["0"]["per_episode"]["task"]  # the guided episodes moved
    policy = Policy.from_checkpoint(CKPT)
    policy.z_guidance = 2.0
    s = evaluate_setting(policy, "maze", {"n_avoid": 1}, episodes=3, seeds=[0])
    assert np.isclose(s["mnc"], runs["2"]["mnc"]["task"]) and np.isclose(
        s["success_rate"], runs["2"]["success_rate"]["task"]
    )


@pytest.mark.skipif(not CKPT.exists(), reason="no shipped maze checkpoint")
def test_on_path_placement_puts_the_circle_on_the_goal_only_path(tmp_path, one_torch_thread):
    """Each kept episode's circle lies on its own goal-only path: that replay crosses it in every episode."""
    out = tmp_path / "paired.json"
    assert (
        _script().main([str(CKPT), "--seeds", "0", "--episodes", "4", "--placement", "on-path", "--json", str(out)])
        == 0
    )
    r = json.loads(out.read_text())
    assert r["setting"] == {"placement": "on-path", "n_avoid": 1, "drawn": 4}
    assert 2 <= r["episodes"] <= 4
    assert r["success_rate"]["no-avoid"] == 1.0  # only episodes that reached the goal are kept
    assert r["mnc"]["no-avoid"] > 0


def test_on_path_placement_is_for_maze(tmp_path):
    fetch = ROOT / "radt" / "checkpoints" / "fetch" / "model.pt"
    if not fetch.exists():
        pytest.skip("no shipped fetch checkpoint")
    with pytest.raises(SystemExit, match="on-path placement is for maze"):
        _script().main([str(fetch), "--episodes", "2", "--placement", "on-path"])


def test_plot_draws_the_changed_episodes_and_refuses_when_none_changed(tmp_path):
    from types import SimpleNamespace

    T = 5
    xy = np.stack([np.linspace(-1.5, 0.5, T + 1), np.full(T + 1, 1.0)], -1)
    states = np.concatenate([xy, np.zeros_like(xy)], -1)[None].repeat(2, 0)

    def ro(mnc):
        return SimpleNamespace(
            states=states,
            lengths=np.array([T, T]),
            mnc_per_episode=np.asarray(mnc),
            tasks=[{"avoid_centroids": [[-0.5, 1.0]]}] * 2,
            goal=states[:, -1],
            seeds=[3, 4],
        )

    out = tmp_path / "episodes.png"
    _script().plot_episodes(str(out), {"task": ro([0.0, 0.2]), "no-avoid": ro([0.4, 0.2])}, [0, 1], "t")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit, match="changed no episode"):
        _script().plot_episodes(
            str(tmp_path / "none.png"), {"task": ro([0.1, 0.2]), "no-avoid": ro([0.1, 0.2])}, [0, 1], "t"
        )
    assert not (tmp_path / "none.png").exists()
