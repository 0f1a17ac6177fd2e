"""Coverage of relabeled prompts against the evaluator's (issue #11): the numbers, the classifier, the CLI."""

import json

import numpy as np

from lab.cli import main
from radt.config import RelabelConfig
from radt.data.coverage import plot_coverage, prompt_coverage, z_from_geometry


def test_classifier_reads_z_when_geometry_decides_it_and_not_otherwise():
    rng = np.random.default_rng(0)
    n = 20000
    g = {
        "width": rng.uniform(0, 0.16, n),
        "offset": rng.uniform(0, 2, n),
        "seglen": rng.uniform(0, 3, n),
        "crossing": rng.random(n) < 0.5,
        "goal_inside": np.zeros(n, bool),
    }
    assert z_from_geometry(g, g["crossing"].astype(np.int64)) > 0.95  # z = crossing: readable
    assert abs(z_from_geometry(g, rng.integers(0, 2, n)) - 0.5) < 0.06  # z independent of geometry


def test_contour_prompts_never_pose_the_evaluated_task_and_path_prompts_do(tiny_fetch, tmp_path):
    contour = prompt_coverage(tiny_fetch, tiny_fetch.spec, RelabelConfig(sampler="contour", w_max=0.16))
    assert contour["evaluator"]["z=1"]["crossing"] > 0.9
    path = prompt_coverage(tiny_fetch, tiny_fetch.spec, RelabelConfig(sampler="path", w_max=0.16, path_windows=32))
    t = path["train"]
    n1, n0 = t["z=1"]["prompts"], t["z=0"]["prompts"]
    assert n1 > 0 and abs(n1 - n0) <= 0.15 * (n1 + n0)  # balanced (the crossing-share thinning is random)
    assert t["z=1"]["crossing"] > 0.5 and t["z=1"]["goal_inside"] == 0.0
    plot_coverage(path, tmp_path / "cov.png")
    assert (tmp_path / "cov.png").read_bytes()[:4] == b"\x89PNG"


def test_cli_coverage_json(tiny_fetch, capsys):
    main(
        [
            "dataset",
            "relabel-stats",
            tiny_fetch.meta["path"],
            "--sampler",
            "path",
            "--coverage",
            "--json",
            "relabel.path_windows=16",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert out["sampler"] == "path" and 0 <= out["z_from_geometry"] <= 1


def test_task_reach_and_visitation_map(tiny_maze, tmp_path, capsys):
    from radt.data.coverage import task_reach

    r = task_reach(tiny_maze, tiny_maze.spec, start_radius=5.0)  # every walk counts as starting near
    assert r["tasks"] == 180 and r["tasks_with_nearby_starts"] == 180
    assert 0.0 <= r["reach_share_mean"] <= 1.0
    # a walk that never moves reaches only goals within the radius of its start
    still = type(tiny_maze)(
        meta=tiny_maze.meta,
        states=np.repeat(tiny_maze.states[:, :1], tiny_maze.states.shape[1], 1),
        actions=tiny_maze.actions,
        terminations=tiny_maze.terminations,
        truncations=tiny_maze.truncations,
        lengths=tiny_maze.lengths,
    )
    assert task_reach(still, still.spec, start_radius=5.0, goal_radius=1e-3)["reach_share_mean"] == 0.0
    main(["dataset", "info", tiny_maze.meta["path"], "--reach", "--map", str(tmp_path / "m.png")])
    out = capsys.readouterr().out
    assert "task reach" in out and (tmp_path / "m.png").read_bytes()[:4] == b"\x89PNG"
