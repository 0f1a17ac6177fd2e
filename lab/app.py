"""`radt-lab serve`: prompt a trained RADT by hand and watch it re-plan.

    server = lab.app.serve("maze", checkpoint="runs/maze/model.pt")
    ... open http://127.0.0.1:<server.port> ...
    server.stop()

Every browser tab is a `Session` with its own scene (client.scene), GUI (lab/gui.py), prompt
(lab/prompt.py) and copy of the policy (adelta and z-guidance are per-tab settings). Dragging the goal or a box
changes the prompt; when the drag ends, the lab's one RolloutScheduler (lab/scheduler.py) rolls the
policy out (several stochastic-start rollouts at once if asked; the jobs of every tab on the same
checkpoint in one batch) and the tab draws the paths with cost, MNC and success. Rollouts never run on viser's event loop; a new request bumps the tab's
generation, a running batch stops at its next step once all its jobs are superseded (or, early on, to
start again with the jobs that arrived since: see RolloutScheduler), and a result whose generation is
stale is dropped.

A checkpoint is RADT's or a paper baseline's (radt-lab baseline train: WGCSL, AM-Lag, RbSL; wrapped as
lab.rollout.BaselinePolicy). A baseline is an MLP whose state holds the regions it was trained with:
a prompt with another box count is kept but not rolled out (the tab says so), and it has no
attention, z or adelta (the tab says so too).

The Runs panel (lab/runs_panel.py) lists the training runs under the recordings root as they
progress, draws a run's curves, and swaps a tab's policy for any checkpoint of a run of this env.

Bad input is shown in the tab that caused it (and logged to the terminal); the server and the
other tabs carry on. A box over the goal or the start is allowed, with a warning: the prompt then
asks for the impossible, and what the policy does with it is worth seeing.
"""

from __future__ import annotations

import copy
import functools
from collections import Counter
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from lab.gui import TabGui
from lab.log import log
from lab.prompt import MAX_ROLLOUTS, PromptEditor, bounded_text
from lab.recording import TabRecording
from lab.rollout import BaselinePolicy, Request, RolloutResult, has_attention, policy_label, tab_requests
from lab.runs_panel import RunsPanel, RunsWatcher
from lab.scenes import PromptError, Task, check_fits_policy, make_scene
from lab.scheduler import Job, RolloutScheduler
from radt.envs import DEFAULT_ENV, EnvPool


def default_checkpoint(env: str) -> Path:
    """Where the shipped checkpoint of an environment lives: radt/checkpoints/<env>/model.pt."""
    import radt

    return Path(radt.__file__).resolve().parent / "checkpoints" / env / "model.pt"


def read_policy(env: str, checkpoint) -> tuple[object | None, str]:
    """(policy, "") or (None, what is wrong with the file and what to do); the callers say what
    happens instead (the server: rollouts off; a tab switching checkpoints: it keeps its policy).
    A RADT checkpoint gives a radt.policy.Policy; a paper baseline's (radt-lab baseline train) its
    MLP policy, wrapped as a lab.rollout.BaselinePolicy so the lab reads both alike."""
    from radt.policy import CheckpointError, Policy

    path = Path(checkpoint) if checkpoint is not None else default_checkpoint(env)
    if not path.is_file():
        return None, (
            f"No checkpoint: `{path}` is missing. Train one with `radt-lab train configs/{env}-small.yaml` "
            f"and start the lab with `radt-lab serve --env {env} --checkpoint <run>/checkpoints/<step>.pt` "
            f"(or copy it to `{default_checkpoint(env)}`)."
        )
    from radt.baselines.common import is_baseline_checkpoint

    if is_baseline_checkpoint(path):
        return read_baseline(env, path)
    try:
        return Policy.from_checkpoint(path, expect_env=env), ""
    except (CheckpointError, ValueError) as e:
        return None, f"Checkpoint refused: {e}."


def read_baseline(env: str, path: Path) -> tuple[object | None, str]:
    """A baseline checkpoint as the lab's policy, or why not (another env's, or one this radt cannot read)."""
    from radt.baselines.common import load_policy as load_baseline
    from radt.envs import spec

    try:
        policy = BaselinePolicy(load_baseline(path))
    except (ValueError, KeyError, TypeError, RuntimeError) as e:  # a version or networks this radt does not read
        return None, f"Checkpoint refused: {e}."
    if policy.spec.name != spec(env).name:
        return None, (
            f"Checkpoint refused: {path} is a {policy.name} baseline checkpoint for env "
            f"{policy.spec.name!r}, expected one for {spec(env).name!r}."
        )
    return policy, ""


def load_policy(env: str, checkpoint) -> tuple[object | None, str]:
    """The server's policy: (policy, "") or (None, a message saying what is wrong and what to do)."""
    policy, problem = read_policy(env, checkpoint)
    return policy, (f"{problem} The scene works; rollouts are off." if problem else "")


RECORD_MIN_GAP_S = 2.0  # a tab opens at most one new recording pair this often
MAX_RECORDINGS = 50  # recording pairs one tab may open


# ----------------------------------------------------------------------------------- session
PLAN_GRAPH_FILE = "plan-graph.npz"  # beside a checkpoint: the data graph its Plan waypoints box plans over


@functools.lru_cache(maxsize=4)
def _plan_graph(path: str, mtime: float):
    from radt.plan import read_graph

    return read_graph(path)


class Session:
    """One browser tab: its scene, prompt (lab/prompt.py), GUI (lab/gui.py), policy copy, place in
    the lab's RolloutScheduler (lab/scheduler.py) and recording (lab/recording.py). It takes the
    edits the GUI and the gizmos hand it, and turns an accepted prompt into a job."""

    def __init__(self, lab: "LabServer", client):
        self.lab, self.client = lab, client
        self.env = lab.env
        self.lock = threading.RLock()
        self.scene = make_scene(self.env, client.scene)
        self.scene.build()
        self.prompt = PromptEditor(self.scene.spec, self.scene.default_task())
        self.policy = copy.deepcopy(lab.policy) if lab.policy is not None else None
        # what this tab prompts: the server's checkpoint until the Runs panel loads another
        self.checkpoint_path, self.problem = lab.checkpoint_path, lab.problem
        self.pool = EnvPool(lab.make_env)  # this tab's own envs: tabs roll out side by side
        self.result: RolloutResult | None = None
        self.counterfactual_results: list[RolloutResult] = []
        self._record_starts: list[float] = []  # when this tab's Record toggle opened each file pair
        self.messages: list[str] = []
        self.timings: list[dict] = []  # per published rollout: request -> path sent (benchmark)
        self.recording = TabRecording(self.env, self.scene.spec.box_dims, lab.recordings_root, client.client_id)
        self._t_edit: float | None = None  # when the drag that changed the prompt ended
        self.drag_events: Counter[str] = Counter()  # gizmo events handled, by phase (tests wait on them)
        self.worker = lab.scheduler.queue(self)  # this tab's jobs, run by the lab's one scheduler
        self.gui = TabGui(self)
        self.runs = RunsPanel(self, lab.runs)
        self.scene.set_task(self.prompt.task, self._on_drag)
        self.scene.set_camera(client.camera)  # framed on the task just drawn
        if self.policy is not None:
            self.request_rollout()

    def say(self, messages: list[str]) -> None:
        """Show messages in this tab (replacing the previous ones) and log them to the terminal."""
        self.messages = list(messages)
        for m in messages:
            log(f"client {self.client.client_id}: {m}")
        self.gui.show_status()

    # -- editing the prompt ---------------------------------------------------------------------
    def _apply(self, task: Task, rebuild: bool = False, revert=None) -> bool:
        """Check a new prompt; take it (redraw, rollout) or refuse it (message, previous prompt kept)."""
        with self.lock:
            try:
                warnings = self.prompt.take(task)
            except PromptError as e:
                self.say([f"{e}. The previous prompt stays."])
                if revert is not None:
                    revert()
                self.scene.set_task(self.prompt.task, self._on_drag)  # put dragged gizmos back
                return False
            self.scene.set_task(task, self._on_drag)
            if rebuild:
                self.gui.rebuild_boxes()
            self.say(warnings)
            self.request_rollout()
            return True

    def set_boxes(self, centers, sizes) -> bool:
        """Replace every box at once (the API the tests and "Remove all" use)."""
        return self._apply(self.prompt.with_boxes(centers, sizes), rebuild=True)

    def set_goal(self, goal) -> bool:
        ok = self._apply(self.prompt.with_goal(goal))
        self.gui.goal_text.value = self.scene.format_point(self.prompt.task.goal)
        return ok

    def edit_point(self, what: str, text: str) -> None:
        """The goal or the start typed in its text field (refused unread when longer than a point can be)."""
        try:
            x = self.scene.parse_point(bounded_text(text, what), what)
        except PromptError as e:
            self.say([str(e)])
            return
        if what == "goal":
            self.set_goal(x)
        else:
            t = self.prompt.with_start(x)
            self.gui.random_start.value = False
            self._apply(t)

    def edit_box(self, name: str, centre=None, size=None, revert=None) -> None:
        """Box `name` moved or resized in its folder; a refused size is set back in `revert` (its field)."""
        with self.lock:
            t = self.prompt.with_box(name, centre=centre, size=size)
            if t is None:
                return
            undo = None
            if revert is not None:
                old = tuple(float(v) for v in self.prompt.task.sizes[self.prompt.task.names.index(name)])
                undo = lambda: setattr(revert, "value", old)  # noqa: E731
            self._apply(t, revert=undo)

    def remove_box(self, name: str) -> None:
        with self.lock:
            t = self.prompt.without_box(name)
            if t is not None:
                self._apply(t, rebuild=True)

    def add_box(self) -> None:
        with self.lock:
            try:
                c, w = self.scene.new_box(self.prompt.task)
            except PromptError as e:
                self.say([str(e)])
                return
            self._apply(self.prompt.with_new_box(c, w), rebuild=True)

    def add_picked(self, choice: str) -> None:
        """Cardio: the avoid state picked in the dropdown becomes a box."""
        with self.lock:
            state = self.scene.candidates().get(choice)
            if state is not None:
                self._apply(
                    self.prompt.with_new_box(state, np.full(state.shape, self.scene.default_size)), rebuild=True
                )

    def _on_drag(self, what: str, index: int, x: np.ndarray, phase: str) -> None:
        """A gizmo moved. The prompt changes at the drag's end only: one rollout per drag."""
        try:
            if phase == "end":
                self._drag_ended(what, index, x)
        finally:  # counted once handled, so that a test can wait on the event instead of a sleep
            self.drag_events[phase] += 1

    def _drag_ended(self, what: str, index: int, x: np.ndarray) -> None:
        t0 = time.perf_counter()
        with self.lock:
            t = self.prompt.dragged(what, index, x)
            if t is None:
                return
            if what == "goal":
                self.gui.goal_text.value = self.scene.format_point(x)
            else:
                self.gui.show_box_centre(self.prompt.task.names[index], x)
            self._t_edit = t0
            self._apply(t)

    def new_seed(self) -> None:
        self.gui.seed.value = int(self.gui.seed.value) + MAX_ROLLOUTS
        self.request_rollout()  # a new seed is a new rollout, not only a new number in the field

    # -- rollouts -------------------------------------------------------------------------------
    def request_rollout(self) -> int:
        """Queue a rollout of the current prompt; returns its generation (0: none, no policy)."""
        if self.policy is None:
            return 0
        with self.lock:
            random_start = bool(self.gui.random_start.value)
            t = self.prompt.for_rollout(1 if self.gui.z_box.value else 0, random_start)
            try:
                check_fits_policy(self.policy, t)
            except PromptError as e:
                self._not_run(str(e))
                return 0
            inputs = self.gui.read_rollout_inputs(
                self.policy.adelta, self.trained_z_guidance(), self.trained_action_gain()
            )
            if inputs.notes:
                self.say(list(inputs.notes.values()))
            self.gui.show_queued(self.worker.generation + 1, inputs.n, inputs.seed)
            # a baseline has no adelta and no z to flip: one value each, so that its tabs' jobs share a batch
            radt = has_attention(self.policy)
            adelta = inputs.adelta if radt else 0.0
            job = Job(
                task=t,
                seed=inputs.seed,
                n=inputs.n,
                random_start=random_start,
                adelta=adelta,
                z_guidance=inputs.z_guidance if radt else 0.0,
                action_gain=inputs.action_gain if radt and not self.scene.spec.discrete else 1.0,
                t_request=self._t_edit or time.perf_counter(),
                counterfactuals=self.shows_counterfactuals(),
                plan=bool(self.gui.plan_box.value) and self.plan_graph_path() is not None,
            )
            self._t_edit = None
            return self.worker.submit(job)

    def _not_run(self, why: str) -> None:
        """The prompt is kept (a user adding boxes one by one passes through counts the policy cannot
        read) but not rolled out: the tab says why, and a rollout of the previous prompt still queued
        or running is dropped, so that it is not drawn as this prompt's."""
        with self.lock:
            self.worker.cancel()
            self._t_edit = None
            self.say([m for m in self.messages if m != why] + [why])
            self.gui.show_not_run(why)

    def wait(self, gen: int, timeout: float = 30.0) -> RolloutResult | None:
        """The result of generation `gen` (tests, benchmark); None if it did not finish in time."""
        return self.result if self.worker.wait(gen, timeout) else None

    def shows_counterfactuals(self) -> bool:
        """Whether this tab's rollouts are shown beside their counterfactuals: the Counterfactuals
        box, for a RADT policy (a baseline reads no z, and a goal-only prompt has fewer regions than
        its state holds)."""
        return bool(self.gui.counterfactual_box.value) and has_attention(self.policy)

    def _shipped_decoding(self, key: str, paper: float) -> float:
        """A decoding choice this tab's checkpoint was shipped with (its model config's `key`); `paper`,
        the paper's decoding, for a baseline or a config without it."""
        model = getattr(self.policy, "model", None)
        return float(getattr(getattr(model, "cfg", None), key, paper) or paper)

    def trained_z_guidance(self) -> float:
        """The z-guidance this tab's checkpoint was shipped with (model.z_guidance; 0 for the paper's
        decoding and for a baseline): the slider's value on loading it, and what a bad value falls back to."""
        return self._shipped_decoding("z_guidance", 0.0)

    def trained_action_gain(self) -> float:
        """The action gain this tab's checkpoint was shipped with (model.action_gain; 1 for the paper's
        decoding, a baseline and discrete actions): the slider's value on loading it."""
        return self._shipped_decoding("action_gain", 1.0)

    def plan_graph_path(self) -> Path | None:
        """The plan graph shipped beside this tab's checkpoint (plan-graph.npz, radt.plan.write_graph),
        for the Plan waypoints box; None where there is none (a discrete env, a run without one)."""
        if self.checkpoint_path is None or self.scene.spec.discrete:
            return None
        path = Path(self.checkpoint_path).parent / PLAN_GRAPH_FILE
        return path if path.is_file() else None

    def make_planner(self):
        """A fresh radt.plan.WaypointPlanner over this tab's plan graph (called on the scheduler's thread
        for a planned batch; the graph file is read once per process)."""
        from radt.plan import WaypointPlanner

        path = self.plan_graph_path()
        if path is None:
            raise ValueError("Plan waypoints: no plan-graph.npz beside this checkpoint (radt.plan.write_graph)")
        graph = _plan_graph(str(path), path.stat().st_mtime)
        if tuple(graph.dims) != tuple(self.scene.spec.box_dims):
            raise ValueError(
                f"Plan waypoints: {path} is a graph over dims {list(graph.dims)}, this env's boxes constrain "
                f"{list(self.scene.spec.box_dims)}: another env's graph"
            )
        return WaypointPlanner(graph, self.scene.spec)

    def rollout_requests(self, job: Job) -> list[Request]:
        """This tab's part of a batch (called on the scheduler's thread): its rollout, then the
        counterfactuals of the first one (lab.rollout.counterfactuals) where the job asks for them."""
        # a baseline trained among Cao's solid regions rolls out among solid regions, as it was evaluated
        env_kwargs = getattr(self.policy, "env_kwargs", None) or {}
        envs = self.pool.get(self.scene.spec.name, job.n + (2 if job.counterfactuals else 0), **env_kwargs)
        return tab_requests(
            self.scene.spec,
            job.task,
            envs,
            job.n,
            job.seed,
            attention=has_attention(self.policy),
            capture=self.scene.capture,
            with_counterfactuals=job.counterfactuals,
        )

    def publish(self, gen: int, job: Job, results: list[RolloutResult]) -> None:
        """Draw a finished rollout, and its counterfactuals beside it, in this tab (called on the
        scheduler's thread)."""
        res, others = results[0], list(results[1:])
        with self.client.atomic():
            self.scene.show_rollouts(res.states, res.lengths, res.costs, body_poses=res.body_poses)
            self.scene.show_counterfactuals(others)
            self.scene.show_plan(res.plan_path)
            if self.result is None:  # the tab's first rollout: frame the task with its path (later, the user's camera)
                self.scene.set_camera(self.client.camera)
        t_sent = time.perf_counter()
        self.result = res
        self.counterfactual_results = others
        self.result_task = job.task
        self.gui.show_done(gen, t_sent - job.t_request, res, others)
        self.timings.append({"generation": gen, "latency_s": t_sent - job.t_request, "n": job.n})
        self.gui.show_result(res)
        if res.switched is not None:
            self.gui.show_status()  # RbSL: the status line says how often the recovery actor ran
        self.recording.add(res)
        self.gui.show_recording()

    def rollout_failed(self, e: Exception) -> None:
        """A rollout of this tab failed (called on the scheduler's thread)."""
        self.gui.show_failed(self.worker.generation, e)
        self.say([f"rollout failed: {e}"])

    # -- recording and checkpoints ----------------------------------------------------------------
    @property
    def recorder(self):
        """The open recorder while the Record toggle is on (lab/recording.py), else None."""
        return self.recording.recorder

    def toggle_record(self, on: bool) -> None:
        """Record on: a new .rrd/.mcap pair for this recording session (until Record is off), at most
        one new pair per RECORD_MIN_GAP_S and MAX_RECORDINGS per tab, so that a toggle clicked (or
        scripted) hundreds of times cannot fill the disk with pairs."""
        with self.lock:
            if on and not self.recording.active:
                now = time.monotonic()
                why = ""
                if len(self._record_starts) >= MAX_RECORDINGS:
                    why = (
                        f"Record: this tab has made {MAX_RECORDINGS} recordings, the most one tab may; "
                        "open a new tab to record more"
                    )
                elif self._record_starts and now - self._record_starts[-1] < RECORD_MIN_GAP_S:
                    why = (
                        f"Record: toggled again within {RECORD_MIN_GAP_S:g} s of the last start; "
                        "wait a moment and tick it again"
                    )
                if why:
                    self.gui.record_box.value = False
                    self.say([why])
                    return
                self._record_starts.append(now)
                problem = self.recording.start(self.checkpoint_path)
                if problem:
                    self.gui.record_box.value = False
                    self.say([problem])
                    return
                if self.result is not None:
                    self.recording.add(self.result)
            elif not on:
                self.recording.stop()
            self.gui.show_recording()

    def load_checkpoint(self, path) -> tuple[bool, str]:
        """Make the checkpoint at `path` this tab's policy (other tabs keep theirs) and re-run the
        prompt with it; its trained adelta becomes the slider's. A file that does not load leaves
        the policy as it was. Returns (loaded, a message for the page)."""
        policy, problem = read_policy(self.env, path)
        with self.lock:
            if policy is None:
                keeps = f"This tab keeps `{self.checkpoint_path}`." if self.policy is not None else "Rollouts stay off."
                self.say([f"{problem} {keeps}"])
                return False, f"{problem} {keeps}"
            self.policy, self.checkpoint_path, self.problem = policy, Path(path), ""
            self.gui.plan_box.disabled = self.plan_graph_path() is None  # that checkpoint's own graph, if any
            if has_attention(policy):  # a baseline has no adelta: the sliders keep their values, disabled
                self.gui.adelta.value = float(policy.adelta)
                self.gui.z_guidance.value = self.trained_z_guidance()
                self.gui.action_gain.value = self.trained_action_gain()
            self.gui.show_policy()
            self.say([])
        log(f"client {self.client.client_id}: now prompting {path} ({policy_label(policy)})")
        self.request_rollout()
        return True, f"this tab prompts `{path}` ({policy_label(policy)})"

    def close(self) -> None:
        self.runs.close()
        self.worker.stop()
        self.recording.stop()
        self.pool.close()


# ----------------------------------------------------------------------------------- server
class LabServer:
    """The viser server and its sessions. `policy=` and `make_env=` let tests inject stand-ins."""

    def __init__(
        self,
        env: str = DEFAULT_ENV,
        checkpoint=None,
        host: str = "127.0.0.1",
        port: int = 8080,
        recordings_root="recordings",
        policy=None,
        make_env: Callable | None = None,
        runs_interval: float = 3.0,
    ):
        import torch
        import viser

        from radt.envs import spec

        self.env = spec(env).name
        # One intra-op thread for rollouts: a batch of a few sequences is far too small to gain from
        # more, and on a small CPU the thread pool's spinning made each step many times slower.
        torch.set_num_threads(1)
        self.recordings_root = Path(recordings_root)
        self.make_env = make_env
        self.checkpoint_path = Path(checkpoint) if checkpoint is not None else default_checkpoint(self.env)
        if policy is not None:
            self.policy, self.problem = policy, ""
        else:
            self.policy, self.problem = load_policy(self.env, checkpoint)
        if self.problem:
            log(self.problem)
        # the Runs panels' one poller of the recordings root (every tab subscribes to it)
        self.runs = RunsWatcher(self.recordings_root, runs_interval)
        self.scheduler = RolloutScheduler()
        self.sessions: dict[int, Session] = {}
        self._sessions_cv = threading.Condition()
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.set_panel_label(f"radt-lab · {self.env}")
        self.port = self.server.get_port()
        self.host = host
        self.requested_port = port
        # viser has no authentication: a lab on anything but loopback is open to whoever reaches it
        self.exposed = not _is_loopback(host)
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)
        log(f"{self.env} lab at http://{host}:{self.port}/")

    def _connect(self, client) -> None:
        try:
            session = Session(self, client)
        except Exception as e:  # noqa: BLE001 - one tab failing to build must not take the server down
            log(f"client {client.client_id}: could not build the session: {type(e).__name__}: {e}")
            client.gui.add_markdown(f"⚠️ the lab could not start this tab: {type(e).__name__}: {e}")
            return
        with self._sessions_cv:
            self.sessions[client.client_id] = session
            self._sessions_cv.notify_all()

    def _disconnect(self, client) -> None:
        with self._sessions_cv:
            session = self.sessions.pop(client.client_id, None)
        if session is not None:
            session.close()

    def wait_for_session(self, n: int = 1, timeout: float = 20.0) -> list[Session]:
        """The first n sessions, once that many tabs are connected (tests)."""
        end = time.monotonic() + timeout
        with self._sessions_cv:
            while len(self.sessions) < n:
                left = end - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"{len(self.sessions)} of {n} tabs connected after {timeout} s")
                self._sessions_cv.wait(left)
            return [self.sessions[k] for k in sorted(self.sessions)][:n]

    def recordings_text(self) -> str:
        root = self.recordings_root
        files = sorted(list(root.glob("*.rrd")) + list(root.glob("*.mcap"))) if root.is_dir() else []
        if not files:
            return f"no recordings in `{root}` yet"
        lines = [f"`{f.name}` ({f.stat().st_size / 1024:.0f} KB)" for f in files[-20:]]
        return f"in `{root}` (replay with `radt-lab replay FILE`):\n\n" + "\n\n".join(lines)

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/"

    def stop(self) -> None:
        with self._sessions_cv:
            sessions = list(self.sessions.values())
            self.sessions.clear()
        for s in sessions:
            s.close()
        self.scheduler.stop()
        self.runs.stop()
        self.server.stop()


def serve(
    env: str = DEFAULT_ENV,
    checkpoint=None,
    host: str = "127.0.0.1",
    port: int = 8080,
    recordings_root="recordings",
    runs_interval: float = 3.0,
) -> LabServer:
    """Start the lab and return the running LabServer (`radt-lab serve` then waits for Ctrl-C).
    `runs_interval`: seconds between the Runs panel's polls of `recordings_root`."""
    lab = LabServer(
        env=env,
        checkpoint=checkpoint,
        host=host,
        port=port,
        recordings_root=recordings_root,
        runs_interval=runs_interval,
    )
    if port and lab.port != port:
        print(f"radt-lab: port {port} is busy; serving on {lab.port} instead", flush=True)
    if lab.exposed:
        print(
            f"radt-lab: WARNING: listening on {host}, and the lab has no authentication (viser has none): "
            f"anyone who can reach port {lab.port} can use it. Prefer the default 127.0.0.1 and an SSH tunnel: "
            f"ssh -L {lab.port}:127.0.0.1:{lab.port} HOST",
            flush=True,
        )
    print(f"radt-lab: open {lab.url} in a browser (Ctrl-C to stop)", flush=True)
    return lab


def _is_loopback(host: str) -> bool:
    import ipaddress

    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False
