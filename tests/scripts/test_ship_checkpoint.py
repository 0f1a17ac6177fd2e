"""scripts/ship_checkpoint.py: the model card names what the run changed from its preset."""

import importlib.util
from pathlib import Path

from radt.config import load, to_dict

ROOT = Path(__file__).resolve().parents[2]


def _script():
    spec = importlib.util.spec_from_file_location("ship_checkpoint", ROOT / "scripts" / "ship_checkpoint.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_preset_overrides_are_the_command_lines_changes():
    ship = _script()
    preset = ROOT / "configs" / "maze-small.yaml"
    plain = to_dict(load(preset, ["run.name=anything", "train.seed=0"]))
    assert ship.preset_overrides(plain, "maze-small") == {}  # run.* is bookkeeping; train.seed=0 is the preset's
    tuned = to_dict(load(preset, ["relabel.path_fraction=0.25", "train.lr=2e-4",
                                  "train.init_from=recordings/x/checkpoints/step-000001.pt"]))
    assert ship.preset_overrides(tuned, "maze-small") == {
        "relabel.path_fraction": 0.25, "train.lr": 2e-4, "train.init_from": "recordings/x/checkpoints/step-000001.pt"}
    assert ship.preset_overrides(tuned, "no-such-preset") == {}
