import pytest

from radt.config import ConfigError, flatten, from_dict, load, to_dict


def test_defaults_yaml_and_overrides(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("env: {name: maze}\ntrain: {steps: 10}\n")
    cfg = load(p, ["train.batch_size=7", "record=rrd,mcap"])
    assert (cfg.env.name, cfg.train.steps, cfg.train.batch_size) == ("maze", 10, 7)
    assert cfg.record.sinks == ["rrd", "mcap"]
    assert cfg.model.adelta == 2.0  # dataclass default survives


@pytest.mark.parametrize(
    "override, msg",
    [
        ("train.stepz=3", "stepz"),
        ("train.steps=abc", "steps"),
        ("env.name=atari", "atari"),
        ("relabel.sampler=hull", "hull"),
        ("record=rrd,png", "png"),
        ("nonsense", "key=value"),
        ("model.context_len=-1", "context_len"),
        ("model.box_hamming=-1", "box_hamming"),
        ("model.box_hamming=3 model.box_relative=true", "set one"),
    ],
)
def test_bad_overrides_are_errors(override, msg):
    with pytest.raises(ConfigError, match=msg):
        load(None, override.split())


def test_missing_file():
    with pytest.raises(ConfigError, match="does not exist"):
        load("no/such.yaml")


def test_round_trip_through_dict():
    cfg = load(None, ["model.n_layer=2"])
    again = from_dict(to_dict(cfg))
    assert again == cfg
    assert flatten(to_dict(cfg))["model.n_layer"] == 2


def test_shipped_configs_load():
    import pathlib

    files = sorted(pathlib.Path(__file__).resolve().parents[1].joinpath("configs").glob("*.yaml"))
    assert len(files) >= 6
    for f in files:
        load(f)


def test_context_len_needs_per_batch_segments():
    assert load(None, ["model.context_len=10", "relabel.mode=per_batch"]).model.context_len == 10
    with pytest.raises(ConfigError, match="context_len=10 needs relabel.mode=per_batch"):
        load(None, ["model.context_len=10"])  # the default mode is the paper's paired


def test_configs_with_the_retired_eval_section_still_load(tmp_path):
    """Run folders and checkpoints written before `eval` was retired carry it; it is dropped."""
    old = to_dict(load(None, ["train.steps=5"]))
    old["eval"] = {"episodes": 60, "seeds": [0], "suite": "default", "deterministic": True}
    assert from_dict(old).train.steps == 5
    p = tmp_path / "config.yaml"
    p.write_text("train: {steps: 7}\neval: {episodes: 10}\n")
    assert load(p).train.steps == 7
    assert "eval" not in to_dict(load(p))
