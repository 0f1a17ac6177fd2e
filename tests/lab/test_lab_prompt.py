"""A tab's prompt editing and rollout-field checks (lab/prompt.py), without a server or a browser."""

import numpy as np
import pytest

from lab.prompt import MAX_ROLLOUTS, PromptEditor, check_inputs
from lab.scenes import PromptError, Task
from radt.envs import spec


def maze_editor() -> PromptEditor:
    task = Task(goal=np.array([-1.0, -1.0]), centers=np.array([[0.0, 1.0]]), sizes=np.array([[0.4, 0.4]]), names=["b0"])
    return PromptEditor(spec("maze"), task)


def test_a_candidate_is_the_prompt_only_once_taken():
    ed = maze_editor()
    t = ed.with_goal([1.0, -1.0])
    np.testing.assert_array_equal(ed.task.goal, [-1.0, -1.0])  # a candidate leaves the prompt as it is
    assert ed.take(t) == [] and ed.task is t
    # a refused candidate raises, and the prompt stays
    with pytest.raises(PromptError, match="every size must be > 0"):
        ed.take(ed.with_box("b0", size=np.array([0.0, 0.4])))
    assert ed.task is t
    # a box over the goal is taken, with a warning
    assert any("covers the goal" in w for w in ed.take(ed.with_box("b0", centre=np.array([1.0, -1.0]))))


def test_boxes_keep_their_names_and_a_gone_box_is_no_edit():
    ed = maze_editor()
    ed.take(ed.with_new_box(np.array([0.5, 0.5]), np.array([0.2, 0.2])))
    assert ed.task.names == ["b0", "b2"]
    ed.take(ed.without_box("b0"))
    assert ed.task.names == ["b2"]
    np.testing.assert_array_equal(ed.task.centers, [[0.5, 0.5]])
    assert ed.with_box("b0", centre=np.zeros(2)) is None and ed.without_box("b0") is None
    assert ed.dragged("box", 1, np.zeros(2)) is None  # dragged index past the boxes: the box was removed
    ed.take(ed.with_boxes(np.zeros((2, 2)), np.full((2, 2), 0.1)))  # "Remove all", then two new boxes
    assert len(set(ed.task.names)) == 2


def test_the_job_task_carries_z_and_drops_the_start_for_random_starts():
    ed = maze_editor()
    ed.take(ed.with_start(np.array([0.0, 0.0])))
    t = ed.for_rollout(0, random_start=True)
    assert t.z == 0 and t.start is None and ed.task.start is not None
    np.testing.assert_array_equal(ed.for_rollout(1, random_start=False).start, [0.0, 0.0])


def test_rollout_fields_are_clamped_or_refused_with_a_note():
    ok = check_inputs(3, 2, 1.5, trained_adelta=1.0)
    assert (ok.seed, ok.n, ok.adelta, ok.notes) == (3, 2, 1.5, {})
    bad = check_inputs(-1, 20, float("nan"), trained_adelta=1.0)
    assert (bad.seed, bad.n, bad.adelta) == (0, MAX_ROLLOUTS, 1.0)
    assert list(bad.notes) == ["seed", "n", "adelta"]
    assert bad.notes["seed"] == "Seed -1: expected an integer in [0, 2^31); set to 0"
    assert bad.notes["n"] == f"Rollouts 20: expected 1..{MAX_ROLLOUTS}; clamped"
    assert bad.notes["adelta"] == "adelta nan: expected a number in [0, 5]; kept 1"
    assert check_inputs("x", float("inf"), 9.0, trained_adelta=float("nan")).adelta == 0.0


def test_z_guidance_field_is_kept_in_range_or_falls_back_to_the_checkpoints():
    ok = check_inputs(0, 1, 1.0, 1.0, z_guidance=2.5, trained_z_guidance=1.0)
    assert ok.z_guidance == 2.5 and ok.notes == {}
    for typed in (float("nan"), -0.5, 4.5, "x"):
        bad = check_inputs(0, 1, 1.0, 1.0, z_guidance=typed, trained_z_guidance=1.0)
        assert bad.z_guidance == 1.0 and list(bad.notes) == ["z_guidance"]
        assert bad.notes["z_guidance"] == f"z-guidance {typed!r}: expected a number in [0, 4]; kept 1"
    assert check_inputs(0, 1, 1.0, 1.0, z_guidance=9.0, trained_z_guidance=float("nan")).z_guidance == 0.0


def test_action_gain_field_is_kept_in_range_or_falls_back_to_the_checkpoints():
    ok = check_inputs(0, 1, 1.0, 1.0, action_gain=3.0, trained_action_gain=4.0)
    assert ok.action_gain == 3.0 and ok.notes == {}
    for typed in (float("nan"), 0.0, -1.0, 9.0, "x"):
        bad = check_inputs(0, 1, 1.0, 1.0, action_gain=typed, trained_action_gain=4.0)
        assert bad.action_gain == 4.0 and list(bad.notes) == ["action_gain"]
        assert bad.notes["action_gain"] == f"action gain {typed!r}: expected a number in [0.25, 8]; kept 4"
    # a checkpoint's own value out of the field's range falls back to the paper's decoding, 1
    assert check_inputs(0, 1, 1.0, 1.0, action_gain=20.0, trained_action_gain=float("nan")).action_gain == 1.0


def test_typed_text_longer_than_a_point_is_refused_unread():
    import time

    from lab.prompt import MAX_TEXT, bounded_text
    from lab.scenes import PromptError

    assert bounded_text("1, 2", "goal") == "1, 2"
    assert bounded_text("x" * MAX_TEXT, "goal") == "x" * MAX_TEXT
    huge = "1" * 20_000_000
    t0 = time.perf_counter()
    with pytest.raises(PromptError, match=r"goal: 20,000,000 characters typed \('1111") as e:
        bounded_text(huge, "goal")
    assert time.perf_counter() - t0 < 0.1 and len(str(e.value)) < 200  # the message quotes a prefix only
