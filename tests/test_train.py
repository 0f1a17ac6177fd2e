import json

import torch

from radt.config import load
from radt.policy import Policy
from radt.train import train

TINY = [
    "model.n_layer=1",
    "model.n_head=2",
    "model.embed_dim=16",
    "model.max_timestep=512",
    "train.batch_size=4",
    "train.ckpt_every=4",
    "train.eval_episodes=2",
    "train.log_every=2",
    "train.threads=1",
    "relabel.w_max=0.4",
]


def _cfg(data, root, steps, extra=()):
    return load(
        "configs/maze-small.yaml",
        [f"data.path={data.meta['path']}", f"run.root={root}", f"train.steps={steps}", *TINY, *extra],
    )


def test_run_directory_holds_every_part(tiny_maze, tmp_path):
    run = train(_cfg(tiny_maze, tmp_path, 8), progress=False)
    for part in (
        "config.yaml",
        "run.json",
        "status.json",
        "metrics.jsonl",
        "trainer.pt",
        "chosen.json",
        "model.pt",
        "checkpoints/step-000004.pt",
        "checkpoints/step-000008.pt",
    ):
        assert (run / part).exists(), part
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    kinds = [x["kind"] for x in lines]
    assert kinds.count("train") == 4 and kinds.count("eval") == 2
    assert {"loss", "action_loss", "avoid_loss", "lr", "tokens_per_s"} <= set(lines[1])
    # every checkpoint evaluation also runs the prompt ablations: the gate, measured while training
    ev = [x for x in lines if x["kind"] == "eval"]
    assert all({"mnc_z0", "success_rate_z0", "mnc_no_avoid", "success_rate_no_avoid"} <= set(x) for x in ev)
    status = json.loads((run / "status.json").read_text())
    assert status["state"] == "finished" and status["step"] == 8
    chosen = json.loads((run / "chosen.json").read_text())
    pol = Policy.from_checkpoint(run / "model.pt", expect_env="maze")
    assert pol.step == chosen["step"]
    run2 = json.loads((run / "run.json").read_text())
    assert run2["preset"] == "maze-small" and "torch" in run2["versions"] and run2["git_revision"]


def test_resume_is_exact(tiny_maze, tmp_path):
    straight = train(_cfg(tiny_maze, tmp_path / "a", 8), progress=False)
    first = train(_cfg(tiny_maze, tmp_path / "b", 4), progress=False)
    resumed = train(resume=first, progress=False, overrides_on_resume={"train.steps": 8})
    a = torch.load(straight / "trainer.pt", weights_only=True)
    b = torch.load(resumed / "trainer.pt", weights_only=True)
    assert a["step"] == b["step"] == 8
    for k in a["model"]:
        assert torch.equal(a["model"][k], b["model"][k]), k
    la = [json.loads(x) for x in (straight / "metrics.jsonl").read_text().splitlines() if '"train"' in x]
    lb = [json.loads(x) for x in (resumed / "metrics.jsonl").read_text().splitlines() if '"train"' in x]
    assert [x["loss"] for x in la] == [x["loss"] for x in lb]


def test_env_mismatch_is_an_error(tiny_maze, tmp_path):
    import pytest

    from radt.config import ConfigError

    cfg = _cfg(tiny_maze, tmp_path, 2, ["env.name=fetch"])
    with pytest.raises(ConfigError, match="holds 'maze' data"):
        train(cfg, progress=False)
    assert not any(tmp_path.iterdir())  # no run directory is left behind for a config that cannot run


def test_global_rng_states_round_trip_exactly():
    import random

    import numpy as np

    from radt.train import _rng_state, _set_rng_state

    np.random.random(7)
    np.random.normal()  # leaves a cached Gaussian behind
    random.gauss(0, 1)
    st = _rng_state()
    want = (
        np.random.random(3).tolist(),
        np.random.normal(),
        random.random(),
        random.gauss(0, 1),
        torch.rand(2).tolist(),
    )
    _set_rng_state(st)
    got = (
        np.random.random(3).tolist(),
        np.random.normal(),
        random.random(),
        random.gauss(0, 1),
        torch.rand(2).tolist(),
    )
    assert got == want


def test_on_path_prompts_train_end_to_end(tiny_fetch, tmp_path):
    """sampler=path with the contour mix, box-free prompts, the constrained box token and the
    box-ahead weight: a run that trains, evaluates, and whose checkpoint loads as a policy."""
    cfg = load(
        "configs/fetch-small.yaml",
        [
            f"data.path={tiny_fetch.meta['path']}",
            f"run.root={tmp_path}",
            "train.steps=4",
            *TINY,
            "relabel.w_max=0.16",
            "relabel.sampler=path",
            "relabel.mix_sampler=contour",
            "relabel.mix_fraction=0.3",
            "relabel.box_free_fraction=0.1",
            "model.box_token=constrained",
            "train.box_ahead_weight=3",
        ],
    )
    run = train(cfg, progress=False)
    pol = Policy.from_checkpoint(run / "model.pt", expect_env="fetch")
    assert pol.model.cfg.box_token == "constrained" and float(pol.model.box_keep[3]) == 0.0


def test_wall_budget_stops_with_a_last_checkpoint(tiny_maze, tmp_path):
    run = train(_cfg(tiny_maze, tmp_path, 1000, ["train.max_minutes=0.0001"]), progress=False)
    status = json.loads((run / "status.json").read_text())
    assert status["state"] == "finished" and status["step"] < 1000
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert [x["step"] for x in lines if x["kind"] == "eval"] == [status["step"]]
    assert (run / "model.pt").exists()


def test_cpu_bf16_autocast_trains(tiny_maze, tmp_path):
    import pytest

    if not torch.ops.mkldnn._is_mkldnn_bf16_supported():
        with pytest.raises(Exception, match="no bf16 units"):
            train(_cfg(tiny_maze, tmp_path, 4, ["train.autocast=bf16"]), progress=False)
        return
    run = train(_cfg(tiny_maze, tmp_path, 4, ["train.autocast=bf16"]), progress=False)
    lines = [json.loads(x) for x in (run / "metrics.jsonl").read_text().splitlines()]
    assert all(torch.isfinite(torch.tensor(x["loss"])) for x in lines if x["kind"] == "train")


def test_init_from_starts_from_another_runs_weights(tiny_maze, tmp_path):
    import pytest

    from radt.config import ConfigError

    source = train(_cfg(tiny_maze, tmp_path / "a", 4), progress=False)
    # lr 0: the weights the run starts from are the ones its checkpoints hold
    tuned = train(
        _cfg(
            tiny_maze,
            tmp_path / "b",
            4,
            [f"train.init_from={source / 'model.pt'}", "train.lr=0", "train.weight_decay=0"],
        ),
        progress=False,
    )
    a = torch.load(source / "model.pt", weights_only=True)["model"]
    b = torch.load(tuned / "checkpoints" / "step-000004.pt", weights_only=True)["model"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    fresh = train(_cfg(tiny_maze, tmp_path / "c", 4, ["train.lr=0", "train.weight_decay=0"]), progress=False)
    c = torch.load(fresh / "checkpoints" / "step-000004.pt", weights_only=True)["model"]
    assert not all(torch.equal(a[k], c[k]) for k in a)  # without it the run starts from its own init
    # another model is refused, naming the field, before a run directory exists
    with pytest.raises(ConfigError, match=r"model\.embed_dim \(16 there, 32 here\)"):
        train(_cfg(tiny_maze, tmp_path / "d", 2, [f"train.init_from={source}", "model.embed_dim=32"]), progress=False)
    with pytest.raises(ConfigError, match="init_from"):
        train(_cfg(tiny_maze, tmp_path / "d", 2, [f"train.init_from={tmp_path / 'nope.pt'}"]), progress=False)
    assert not (tmp_path / "d").exists()


def test_data_collected_among_solid_obstacles_is_refused(tiny_maze, tmp_path):
    import json as _json
    import shutil

    import pytest

    from radt.config import ConfigError

    solid = tmp_path / "solid"
    shutil.copytree(tiny_maze.meta["path"], solid)
    meta = _json.loads((solid / "meta.json").read_text())
    meta["avoid_regions"] = [[[0.0, 0.0]]] * 3  # what `collect --impassable` stores
    (solid / "meta.json").write_text(_json.dumps(meta))
    cfg = load(
        "configs/maze-small.yaml", [f"data.path={solid}", f"run.root={tmp_path / 'runs'}", "train.steps=2", *TINY]
    )
    with pytest.raises(ConfigError, match="solid obstacles"):
        train(cfg, progress=False)
    assert not (tmp_path / "runs").exists()
