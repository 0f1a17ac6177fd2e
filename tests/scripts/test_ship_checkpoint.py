"""scripts/ship_checkpoint.py: the model card names what the run changed from its preset."""

from pathlib import Path

from radt.config import load, to_dict
from script_module import load_script

ROOT = Path(__file__).resolve().parents[2]


def _script():
    return load_script("ship_checkpoint")


def test_preset_overrides_are_the_command_lines_changes():
    ship = _script()
    preset = ROOT / "configs" / "maze-small.yaml"
    plain = to_dict(load(preset, ["run.name=anything", "train.seed=0"]))
    assert ship.preset_overrides(plain, "maze-small") == {}  # run.* is bookkeeping; train.seed=0 is the preset's
    tuned = to_dict(
        load(
            preset,
            ["relabel.path_fraction=0.25", "train.lr=2e-4", "train.init_from=recordings/x/checkpoints/step-000001.pt"],
        )
    )
    assert ship.preset_overrides(tuned, "maze-small") == {
        "relabel.path_fraction": 0.25,
        "train.lr": 2e-4,
        "train.init_from": "recordings/x/checkpoints/step-000001.pt",
    }
    assert ship.preset_overrides(tuned, "no-such-preset") == {}


def test_curve_table_adds_the_longest_trips_and_on_path_where_logged():
    ship = _script()
    plain = [{"step": 500, "mnc": 0.02, "success_rate": 0.5}]
    assert ship.curve_table(plain).splitlines()[0] == "| step | MNC | SR | MNC z0 | MNC no-avoid |"
    maze = [
        {
            "step": 500,
            "mnc": 0.02,
            "success_rate": 0.5,
            "mnc_z0": 0.03,
            "mnc_no_avoid": 0.04,
            "success_rate_trip_1": 1.0,
            "success_rate_trip_6": 0.25,
        },
        {
            "step": 1000,
            "mnc": 0.01,
            "success_rate": 0.7,
            "success_rate_trip_6": 0.5,
            "on_path_task_minus_no_avoid": -0.031,
            "on_path_task_minus_no_avoid_se": 0.01,
        },
    ]
    lines = ship.curve_table(maze).splitlines()
    assert lines[0].endswith("| SR 6-cell trips | on-path task - no-avoid (± s.e.) |")
    assert lines[2] == "| 500 | 0.0200 | 0.500 | 0.0300 | 0.0400 | 0.2500 | - |"
    assert lines[3] == "| 1000 | 0.0100 | 0.700 | - | - | 0.5000 | -0.0310 ± 0.0100 |"
    # maze's MNC in 1e-2, named in the headers
    scaled = ship.curve_table(maze, 100.0).splitlines()
    assert scaled[0].startswith("| step | MNC (1e-2) | SR | MNC z0 (1e-2) | MNC no-avoid (1e-2) |")
    assert scaled[3] == "| 1000 | 1.0000 | 0.700 | - | - | 0.5000 | -3.1000 ± 1.0000 |"


def test_with_decoding_writes_a_named_copy_and_refuses_bad_values(tmp_path):
    import pytest
    import torch

    from radt.config import Config, ModelConfig
    from radt.model import RADT
    from radt.policy import checkpoint_dict, read_checkpoint

    ship = _script()
    cfg = Config()
    cfg.env.name = "maze"
    cfg.model = ModelConfig(n_layer=1, n_head=1, embed_dim=8, max_timestep=8)
    src = tmp_path / "step-000010.pt"
    torch.save(checkpoint_dict(RADT(cfg.model, 4, 2, False, max_len=8), cfg, "maze", 10), src)
    before = src.read_bytes()
    out = ship.with_decoding(src, {"z_guidance": 4.0, "action_gain": 3.0})
    assert out.name == "step-000010-z_guidance-4-action_gain-3.pt" and src.read_bytes() == before
    model = read_checkpoint(out)["config"]["model"]
    assert (model["z_guidance"], model["action_gain"]) == (4.0, 3.0)
    with pytest.raises(SystemExit, match="--action-gain: model.action_gain: -1.0; expected"):
        ship.with_decoding(src, {"action_gain": -1.0})
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name, src.name]


def test_project_paths_ship_relative_to_the_project_and_leave_the_rest():
    ship = _script()
    root = ship.ROOT
    cfg = {
        "data": {"path": str(root / "data" / "maze"), "steps": 10},
        "train": {"init_from": str(root / "radt" / "checkpoints" / "maze" / "model.pt"), "lr": 1e-4},
        "run": {"root": "recordings", "name": "x"},
        "model": {"n_layer": 2},
    }
    out = ship.project_paths(cfg)
    assert out["data"] == {"path": "data/maze", "steps": 10}
    assert out["train"] == {"init_from": "radt/checkpoints/maze/model.pt", "lr": 1e-4}
    assert out["run"] == cfg["run"] and out["model"] == cfg["model"]  # relative already; no path key
    assert cfg["data"]["path"] == str(root / "data" / "maze")  # the run's own config is not touched
    outside = {"data": {"path": "/elsewhere/data"}, "train": {"init_from": ""}}
    assert ship.project_paths(outside) == outside  # outside the project: kept as recorded
