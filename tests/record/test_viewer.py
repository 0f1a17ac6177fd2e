"""What the Rerun viewer is given: one episode at a time on the playback timeline, series named for what
they are, and a blueprint with a pane only for what the recording holds."""

import numpy as np
import pytest

from radt import record
from radt.record.layout import PLAYBACK_TIMELINE


def _chunks(path, store=None):
    from rerun.chunk import RrdReader

    return [(c.entity_path, c.to_record_batch()) for c in RrdReader(str(path)).stream(store=store).to_chunks()]


def _panes(path) -> set[str]:
    """The view names of every blueprint the file holds (the viewer shows the last one sent)."""
    from rerun.chunk import RrdReader

    r = RrdReader(str(path))
    names = set()
    for bp in r.blueprints():
        for _, rb in _chunks(path, bp):
            if "ViewBlueprint:display_name" in rb.schema.names:
                names.update(n for row in rb.column("ViewBlueprint:display_name").to_pylist() if row for n in row)
    return names


def _episode(rec, ep, T, k=True):
    tokens = ["z", "i_b", "box[0]", "i_g", "goal", "e", "s_0"]
    attention = [(t, np.full((1, 2, len(tokens)), 1 / len(tokens), np.float32), tokens) for t in range(T)]
    for ev in record.episode_events(
        ep,
        "maze",
        np.ones(4),
        np.zeros((1, 8)),
        1,
        (0, 1),
        np.full((T + 1, 4), ep, np.float32),
        np.zeros((T, 2)),
        np.zeros(T),
        np.zeros((T, 1), bool),
        True,
        attention=attention,
        setting={"n_avoid": 1},
    ):
        rec.emit(ev)
    if k:
        for t in range(T):
            rec.emit(record.Scalars(step=t, values={"avoid_awareness_k": 0.5}, timeline="step", episode=ep))


def test_episodes_play_one_at_a_time_with_named_series(tmp_path):
    rec = record.open_recorder(tmp_path / "eval", sinks=["rrd"], env="maze", timeline=PLAYBACK_TIMELINE)
    rec.emit(record.RunInfo.current("eval", {}))
    rec.emit(record.Scalars(step=7, values={"eval/mnc/n_avoid_1": 0.1}))  # on train_step: not the viewer's timeline
    _episode(rec, 0, 5)
    _episode(rec, 10, 3)
    rec.close()
    chunks = _chunks(rec.paths[0])

    def playback(entity, column):
        return sorted(
            t
            for e, rb in chunks
            if e == entity and column in rb.schema.names and PLAYBACK_TIMELINE in rb.schema.names
            for t in rb.column(PLAYBACK_TIMELINE).to_pylist()
        )

    # episode 10 starts on the playback timeline right after episode 0's last state, where episode 0 is cleared
    assert playback("/maze/episodes/0/path", "LineStrips2D:strips") == list(range(6))
    assert playback("/maze/episodes/10/path", "LineStrips2D:strips") == list(range(6, 10))
    assert playback("/maze/episodes/0", "Clear:is_recursive") == [6]
    assert playback("/attention/0", "Clear:is_recursive") == [6]
    assert playback("/eval/cost/10", "Scalars:scalars") == [7, 8, 9]
    assert playback("/eval/avoid_awareness_k/10", "Scalars:scalars") == [6, 7, 8]
    # on "step" the clear does not exist: every episode's step t is there, overlaid
    assert not any(
        "step" in rb.schema.names
        for e, rb in chunks
        if e == "/maze/episodes/0" and "Clear:is_recursive" in rb.schema.names
    )
    names = {
        e: rb.column("SeriesLines:names").to_pylist()[0] for e, rb in chunks if "SeriesLines:names" in rb.schema.names
    }
    assert names["/eval/cost/10"] == ["cost of episode 10"]
    assert names["/eval/avoid_awareness_k/10"] == ["avoid awareness k of episode 10"]
    assert names["/attention_prompt/10"][2] == "attention on box[0], episode 10"
    # curves only on train_step would be an empty pane on the playback timeline the viewer opens on
    assert "Curves" not in _panes(rec.paths[0])
    assert {"Per step: cost, success, k", "Attention on the prompt", "Attention", "Run"} <= _panes(rec.paths[0])


def test_a_lab_recording_has_no_empty_panes_and_training_has_its_own(tmp_path):
    lab = record.open_recorder(tmp_path / "lab", sinks=["rrd"], env="maze")  # as lab.recording opens it
    lab.emit(record.RunInfo.current("lab", {"env": "maze"}))
    _episode(lab, 0, 4, k=False)
    lab.close()
    panes = _panes(lab.paths[0])
    assert "Curves" not in panes and "Relabel samples" not in panes
    assert {"Maze (top view)", "Per step: cost, success, k"} <= panes
    train = record.open_recorder(tmp_path / "train", sinks=["rrd"], env="maze", timeline="train_step")
    train.emit(record.Scalars(step=1, values={"loss": 1.0}))
    train.emit(record.RelabelSample(sample=0, env="maze", points=np.zeros((3, 2))))
    train.close()
    assert {"Curves", "Relabel samples"} <= _panes(train.paths[0])


@pytest.mark.parametrize("bad", [["box_width", 0.16], "0.16"])
def test_a_prompt_setting_is_a_dict(bad):
    with pytest.raises(ValueError, match="Prompt.setting"):
        record.Prompt(episode=0, env="maze", goal=np.ones(4), avoid_boxes=np.zeros((1, 8)), setting=bad)
