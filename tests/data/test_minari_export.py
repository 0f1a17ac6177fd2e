import numpy as np
import pytest

minari = pytest.importorskip("minari")


def test_export_minari_round_trip(tiny_maze, tmp_path, monkeypatch):
    from radt.data.dataset import export_minari

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path))
    dataset_id = export_minari(tiny_maze, "radt/maze/test-random-v0")
    m = minari.load_dataset(dataset_id)
    assert m.total_episodes == len(tiny_maze) and m.total_steps == tiny_maze.n_steps
    ep = next(iter(m.iterate_episodes([1])))
    np.testing.assert_allclose(ep.observations, tiny_maze.states[1, : tiny_maze.lengths[1] + 1])
    np.testing.assert_allclose(ep.actions, tiny_maze.actions[1, : tiny_maze.lengths[1]])
    np.testing.assert_array_equal(ep.truncations, tiny_maze.truncations[1, : tiny_maze.lengths[1]])
