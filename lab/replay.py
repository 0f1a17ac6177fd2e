"""`radt-lab replay FILE.rrd|FILE.mcap`: play a recording back in the lab's scene.

    server = lab.replay.replay("recordings/lab-maze-....mcap")

Whatever radt.record wrote (the evaluator's episodes, a lab session) is read back through
`radt.record.read`; each episode with a rollout can be chosen, and a timeline slider with
play/pause moves the agent along it, with the prompt (goal, avoid boxes) drawn as it was posed.
An .rrd also opens in the Rerun viewer; the command to do so is printed.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lab.rollout import prompt_positions
from lab.scenes import make_scene, task_from_policy


class ReplayError(ValueError):
    """A recording the replay cannot play (corrupt, foreign, or without any rollout)."""


@dataclass
class Episode:
    episode: int
    prompt: object | None  # radt.record.Prompt
    rollout: object  # radt.record.Rollout
    attention: list = field(default_factory=list)  # radt.record.Attention events, by step

    @property
    def label(self) -> str:
        """What the episode list shows: the setting it was evaluated in (or its prompt) and its outcome."""
        r = self.rollout
        outcome = "success" if r.success else "no success"
        return f"episode {self.episode} · {self.setting_text} · {outcome}, cost {float(r.costs.sum()):.0f} in {r.length} steps"

    @property
    def setting_text(self) -> str:
        """The evaluated setting ("Box Width 0.16", "# Avoid 3"), else the prompt's box count."""
        from radt.envs import spec

        p = self.prompt
        if p is None:
            return "no prompt recorded"
        sp = spec(p.env)
        if p.setting:
            parts = [
                f"{sp.suite_label if k == sp.suite_key and sp.suite_label else k.replace('_', ' ')} {_value(v)}"
                for k, v in p.setting.items()
            ]
            return ", ".join(parts)
        n = len(p.avoid_boxes)
        return f"{n} avoid region{'' if n == 1 else 's'}" + ("" if p.z else ", z = 0")


def _value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else "none" if v is None else str(v)


def load(path) -> tuple[str, list[Episode]]:
    """(env name, episodes with a rollout) of a recording; ReplayError says what is wrong."""
    from radt.record import Attention, Prompt, RecordingError, Rollout, read

    path = Path(path)
    try:
        events = list(read(path))
    except RecordingError as e:
        raise ReplayError(str(e)) from None
    except Exception as e:  # noqa: BLE001 - whatever a damaged file makes a reader raise
        raise ReplayError(f"{path}: could not be read as a radt recording ({type(e).__name__}: {e})") from None
    prompts = {e.episode: e for e in events if isinstance(e, Prompt)}
    rollouts = {e.episode: e for e in events if isinstance(e, Rollout)}
    attention: dict[int, list] = {}
    for e in events:
        if isinstance(e, Attention):
            attention.setdefault(e.episode, []).append(e)
    if not rollouts:
        kinds = sorted({type(e).__name__ for e in events})
        raise ReplayError(
            f"{path}: no rollouts to replay (the recording holds {', '.join(kinds)}); "
            "record an evaluation (radt-lab eval RUN --record) or a lab session (the Record toggle)"
        )
    envs = {r.env for r in rollouts.values()}
    if len(envs) > 1:
        raise ReplayError(f"{path}: rollouts of several environments {sorted(envs)}; expected one")
    env = envs.pop()
    episodes = [
        Episode(ep, prompts.get(ep), rollouts[ep], sorted(attention.get(ep, []), key=lambda a: a.step))
        for ep in sorted(rollouts)
    ]
    return env, episodes


class ReplayServer:
    def __init__(self, path, host: str = "127.0.0.1", port: int = 8080, fps: float = 10.0):
        import viser

        from radt.envs import spec

        from radt.record.state import state_warning

        self.path = Path(path)
        # before the read: a file that finishes while it is read counts as still being written
        self.warning = state_warning(self.path)
        self.env, self.episodes = load(self.path)
        self.spec = spec(self.env)
        self.fps = fps
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port, self.host = self.server.get_port(), host
        self.scene = make_scene(self.env, self.server.scene, editable=False)
        self.scene.build()
        self.scene.set_camera(self.server.initial_camera)
        gui = self.server.gui
        gui.set_panel_label(f"radt-lab replay · {self.path.name}")
        warning = f"\n\n⚠ {self.warning}" if self.warning else ""
        self.info = gui.add_markdown(f"**{self.path.name}** · {self.env} · {len(self.episodes)} episode(s){warning}")
        labels = [e.label for e in self.episodes]
        self.choice = gui.add_dropdown("Episode", options=labels, initial_value=labels[0])
        self.step = gui.add_slider("Step", min=0, max=1, step=1, initial_value=0)
        self.play = gui.add_button("Play / pause")
        self.speed = gui.add_slider("Steps per second", min=1, max=60, step=1, initial_value=int(fps))
        self.detail = gui.add_markdown("")
        self.attention_md = gui.add_markdown("")
        self.playing = False
        self._stop = threading.Event()
        self.choice.on_update(lambda ev: self.show_episode(labels.index(self.choice.value)))
        self.step.on_update(lambda ev: self._show_step())
        self.play.on_click(lambda ev: self.toggle())
        self.current = 0
        self.show_episode(0)
        self._thread = threading.Thread(target=self._player, name="radt-lab replay", daemon=True)
        self._thread.start()

    def show_episode(self, i: int) -> None:
        ep = self.episodes[i]
        self.current = i
        r = ep.rollout
        if ep.prompt is not None:
            task = task_from_policy(self.spec, ep.prompt.goal, ep.prompt.avoid_boxes, ep.prompt.z)
            self.scene.set_task(task)
        costs = r.costs[None]
        self.scene.show_rollouts(r.states[None], np.array([r.length]), costs, body_poses=r.body_poses)
        self.step.max = max(r.length, 1)
        self.step.value = 0
        mnc = float(r.costs.sum()) / max(r.length, 1)
        z = ep.prompt.z if ep.prompt is not None else "?"
        n = len(ep.prompt.avoid_boxes) if ep.prompt is not None else 0
        self.detail.content = (
            f"{r.length} steps · cost {float(r.costs.sum()):.0f} · MNC {mnc:.3f} · "
            f"{'success' if r.success else 'no success'} · {n} avoid box(es) · z = {z}"
        )
        self._show_step()

    def _show_step(self) -> None:
        t = self.scene.show_step(int(self.step.value))
        ep = self.episodes[self.current]
        att = [a for a in ep.attention if a.step <= t]
        if not att:
            self.attention_md.content = (
                "" if not ep.attention else f"attention recorded from step {ep.attention[0].step}"
            )
            return
        a = att[-1]
        pos = prompt_positions(a.tokens) if a.tokens else list(range(a.array.shape[-1]))
        w = a.array[0, 0, -1, pos]  # layer 0, head 0, the newest query
        rows = [f"attention at step {a.step} (layer 0, head 0) → prompt", "", "| token | weight |", "|---|---|"]
        rows += [f"| `{a.tokens[i] if a.tokens else i}` | {v:.3f} |" for i, v in zip(pos, w)]
        self.attention_md.content = "\n".join(rows)

    def toggle(self) -> None:
        r = self.episodes[self.current].rollout
        if not self.playing and int(self.step.value) >= r.length:
            self.step.value = 0  # play again from the start
        self.playing = not self.playing

    def _player(self) -> None:
        while not self._stop.is_set():
            time.sleep(1.0 / max(float(self.speed.value), 1.0))
            if not self.playing:
                continue
            r = self.episodes[self.current].rollout
            t = int(self.step.value)
            if t >= r.length:
                self.playing = False
            else:
                self.step.value = t + 1

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.server.stop()


def rerun_hint(path) -> str:
    return f"This is a Rerun recording; to open it in the Rerun viewer as well: rerun {path}"


def replay(path, host: str = "127.0.0.1", port: int = 8080) -> ReplayServer:
    """Serve the replay of `path` and return the running server (`radt-lab replay` then waits for
    Ctrl-C). ReplayError for a bad file."""
    srv = ReplayServer(path, host=host, port=port)
    print(f"radt-lab replay: {len(srv.episodes)} episode(s) of {srv.env} from {path}; open {srv.url}", flush=True)
    if srv.warning:
        print(f"warning: {srv.warning}", flush=True)
    if Path(path).suffix == ".rrd":
        print(rerun_hint(path), flush=True)
    return srv
