"""A fourth environment, written in this file alone (docs/ARCHITECTURE.md, "Where to add"): a pure-numpy
point that moves in the plane towards a goal past one passable avoid box, registered with radt.envs
(and its lab scene with lab.scenes), then taken through the whole pipeline by the commands a person
types: collect, relabel-stats, a tiny train, eval with the prompt ablations and a recording, and a lab
tab. No file outside this one knows it, so every list of env names, command-line choice and config
check that the pipeline reads must come from the registry."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from radt.envs import Drawing, EnvEntry, ReachAvoidSpec, f32, register, unregister

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "lab"))  # the lab tests' headless client

NAME = "dot"
STEP = 0.15  # the largest move per step, per dimension
SUCCESS = 0.15
WIDTH = 0.3  # the avoid box's default width


class DotEnv(gym.Env):
    """A point in [-1, 1]^2: action (dx, dy) in [-1, 1]^2 moves it by STEP times that; one avoid box
    (passable: the cost counts the steps inside it), drawn halfway between start and goal."""

    metadata = {"render_modes": []}

    def __init__(self, terminate_on_success: bool = True, box_width: float = WIDTH):
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.terminate_on_success = terminate_on_success
        self.box_width = float(box_width)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        o = dict(options or {})
        unknown = set(o) - {"goal", "avoid_boxes", "start_state", "box_width"}
        if unknown:
            raise ValueError(f"dot: unknown reset option(s) {sorted(unknown)}")
        r = self.np_random
        self.x = (
            np.asarray(o["start_state"], np.float32)[:2]
            if o.get("start_state") is not None
            else r.uniform(-0.8, 0.8, 2).astype(np.float32)
        )
        self.goal = (
            np.asarray(o["goal"], np.float32)[:2]
            if o.get("goal") is not None
            else r.uniform(-0.8, 0.8, 2).astype(np.float32)
        )
        if o.get("avoid_boxes") is not None:
            self.boxes = np.asarray(o["avoid_boxes"], np.float32).reshape(-1, 4)
        else:
            c, h = (self.x + self.goal) / 2, float(o.get("box_width", self.box_width)) / 2
            self.boxes = np.concatenate([c - h, c + h])[None].astype(np.float32)
        return self.x.copy(), self._info()

    def _inside(self) -> np.ndarray:
        return np.all((self.x >= self.boxes[:, :2]) & (self.x <= self.boxes[:, 2:]), axis=1)

    def _info(self) -> dict:
        inside = self._inside()
        return {
            "cost": float(inside.any()),
            "is_success": bool(np.linalg.norm(self.x - self.goal) <= SUCCESS),
            "avoid_boxes": self.boxes.copy(),
            "goal_state": self.goal.copy(),
            "inside": inside,
        }

    def step(self, action):
        self.x = np.clip(self.x + STEP * np.clip(np.asarray(action, np.float32), -1, 1), -1, 1).astype(np.float32)
        info = self._info()
        return self.x.copy(), -info["cost"], info["is_success"] and self.terminate_on_success, False, info


ENTRY = EnvEntry(
    spec=ReachAvoidSpec(
        name=NAME,
        env_id="radt-test/Dot-v0",
        state_dim=2,
        action_dim=2,
        discrete=False,
        state_low=f32(-1, -1),
        state_high=f32(1, 1),
        box_dims=(0, 1),
        max_episode_steps=20,
        suite_key="box_width",
        suite_values=(0.3, 0.4),
        suite_label="Box Width",
        default_steps=2_000,
        success_distance=SUCCESS,
    ),
    entry_point=DotEnv,
    drawing=Drawing(view="2d", dims=(0, 1)),
)


def _scene_class():
    from lab.scenes import AGENT_COLOR, GizmoScene, Task

    class DotScene(GizmoScene):
        env = NAME
        legend = "the dot moves in the plane; the gizmos move the goal and the avoid box"
        story = "The task: move the dot from its start to the goal around the red box."
        active_axes = (True, True, False)
        camera = dict(position=(0.0, -0.5, 4.0), look_at=(0.0, 0.0, 0.0))
        view_direction = (0.0, -0.3, 1.0)
        min_view_radius = 1.0
        path_thickness = 0.03
        success_radius = SUCCESS
        default_size = WIDTH

        def default_task(self):
            return Task(goal=[0.6, 0.6], centers=[[0.0, 0.0]], sizes=[[WIDTH, WIDTH]], start=[-0.6, -0.6])

        def to_world(self, x):
            x = np.asarray(x, np.float64)
            return np.concatenate([x, np.zeros(x.shape[:-1] + (1,))], axis=-1)

        def from_world(self, xyz):
            return np.asarray(xyz, np.float64)[..., :2]

        def box_extent(self, size):
            return (float(size[0]), float(size[1]), 0.02)

        def build_static(self):
            self.dot = self.scene.add_icosphere("/rollout/dot", radius=0.04, color=AGENT_COLOR)

        def place_agent(self, t, state):
            self.dot.position = tuple(self.to_world(state[:2]))

    return DotScene


@pytest.fixture(scope="module")
def dot():
    from lab.scenes import register_scene, unregister_scene

    register(ENTRY)
    register_scene(_scene_class())
    yield NAME
    unregister_scene(NAME)
    unregister(NAME)


def _cli(*argv) -> None:
    from lab.cli import main

    assert main([str(a) for a in argv]) == 0, argv


def test_the_registry_knows_it_everywhere(dot):
    from radt import config
    from radt.envs import entry, make, names

    assert names()[-1] == NAME and NAME in config.ENV_NAMES
    assert entry("radt-test/Dot-v0").name == NAME
    from gymnasium.utils.env_checker import check_env

    check_env(make(NAME).unwrapped, skip_render_check=True)
    from lab.gui import legend_text

    assert legend_text(NAME).startswith("the dot moves in the plane")
    cfg = config.load(None, [f"env.name={NAME}"])
    assert cfg.env.name == NAME
    with pytest.raises(config.ConfigError, match="only maze can take"):
        config.load(None, [f"env.name={NAME}", "train.eval_on_path=true"])


def test_collect_train_eval_record_and_a_lab_tab(dot, tmp_path, capsys):
    from radt import record
    from radt.data.dataset import Dataset

    data, runs = tmp_path / "data", tmp_path / "runs"
    # collect: episodes of random actions (in this process: the env is registered only here)
    _cli("collect", NAME, "--steps", 600, "--out", data, "--workers", 1)
    ds = Dataset.load(data)
    assert ds.meta["env"] == NAME and ds.n_steps >= 600 and ds.states.shape[-1] == 2
    # relabel-stats with the entry's paper sampler (uniform)
    _cli("dataset", "relabel-stats", data)
    assert "uniform" in capsys.readouterr().out

    # a tiny train, whose checkpoint evaluations run the prompt ablations on the entry's suite
    from radt.config import load
    from radt.train import train

    cfg = load(
        None,
        [
            f"env.name={NAME}",
            f"data.path={data}",
            f"run.root={runs}",
            "run.name=dot-tiny",
            "train.steps=4",
            "model.n_layer=1",
            "model.n_head=2",
            "model.embed_dim=16",
            "model.max_timestep=64",
            "train.batch_size=4",
            "train.ckpt_every=4",
            "train.eval_episodes=2",
            "train.log_every=2",
            "train.threads=1",
            "relabel.w_max=0.4",
        ],
    )
    run = Path(train(cfg, progress=False))
    evals = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    evals = [e for e in evals if e.get("kind") == "eval"]
    assert evals and {"mnc", "success_rate"} <= set(evals[-1])

    # eval: the task and each ablation, stored under its own name; the task run recorded
    for prompt in ("task", "z0", "no-avoid"):
        _cli("eval", run, "--episodes", 3, "--prompt", prompt, *(["--record"] if prompt == "task" else []))
    stored = sorted(p.name for p in (run / "eval").glob("*.json"))
    task = [n for n in stored if "z0" not in n and "no-avoid" not in n]
    assert len(task) == 1 and any("z0" in n for n in stored) and any("no-avoid" in n for n in stored), stored
    result = json.loads((run / "eval" / task[0]).read_text())
    assert result["env"] == NAME and [s["setting"] for s in result["settings"]] == [
        {"box_width": 0.3},
        {"box_width": 0.4},
    ]
    rrd = sorted(run.rglob("*.rrd")) + sorted(run.rglob("*.mcap"))
    assert rrd, "no recording written"
    for f in rrd:
        events = list(record.read(f))
        rollouts = [e for e in events if type(e).__name__ == "Rollout"]
        assert rollouts and all(e.env == NAME for e in rollouts)
    from lab.replay import load as load_recording

    env, episodes = load_recording(rrd[0])
    assert env == NAME and episodes

    # a lab tab on the trained checkpoint: its scene, its words, a rollout
    from viser_client import FakeViserClient

    from lab.app import LabServer

    lab = LabServer(NAME, checkpoint=run / "model.pt", port=0, recordings_root=tmp_path / "recordings")
    try:
        client = FakeViserClient(lab.port)
        s = lab.wait_for_session(1, timeout=90)[0]
        res = s.wait(1, 120)
        assert res is not None and res.states.shape[-1] == 2
        assert "**The task**: move the dot" in s.gui.story_md.content
        assert not any("failed" in m for m in s.messages), s.messages
        client.close()
    finally:
        lab.stop()
