"""`radt-lab serve`: prompt a trained RADT by hand and watch it re-plan.

    server = lab.app.serve("maze", checkpoint="runs/maze/model.pt")
    ... open http://127.0.0.1:<server.port> ...
    server.stop()

Every browser tab is a `Session` with its own scene (client.scene), GUI, prompt and copy of the
policy (adelta is a per-tab setting). Dragging the goal or a box changes the prompt; when the drag
ends, the lab's one RolloutScheduler rolls the policy out (several stochastic-start rollouts at once
if asked; the jobs of every tab on the same checkpoint in one batch) and the tab draws the paths with
cost, MNC and success. Rollouts never run on viser's event loop; a new request bumps the tab's
generation, a running batch stops at its next step once all its jobs are superseded (or, early on, to
start again with the jobs that arrived since: see RolloutScheduler), and a result whose generation is
stale is dropped.

The Runs panel (lab/runs_panel.py) lists the training runs under the recordings root as they
progress, draws a run's curves, and swaps a tab's policy for any checkpoint of a run of this env.

Bad input is shown in the tab that caused it (and logged to the terminal); the server and the
other tabs carry on. A box over the goal or the start is allowed, with a warning: the prompt then
asks for the impossible, and what the policy does with it is worth seeing.
"""

from __future__ import annotations

import copy
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from lab.log import log
from lab.recording import TabRecording
from lab.rollout import Request, RolloutResult
from lab.runs_panel import RunsPanel, RunsWatcher
from lab.scenes import MAX_BOXES, PromptError, Task, check_task, make_scene, policy_boxes
from lab.scheduler import Job, RolloutScheduler
from radt.envs import EnvPool

MAX_ROLLOUTS = 8


def default_checkpoint(env: str) -> Path:
    """Where the shipped checkpoint of an environment lives: radt/checkpoints/<env>/model.pt."""
    import radt

    return Path(radt.__file__).resolve().parent / "checkpoints" / env / "model.pt"


def read_policy(env: str, checkpoint) -> tuple[object | None, str]:
    """(policy, "") or (None, what is wrong with the file and what to do); the callers say what
    happens instead (the server: rollouts off; a tab switching checkpoints: it keeps its policy)."""
    from radt.policy import CheckpointError, Policy

    path = Path(checkpoint) if checkpoint is not None else default_checkpoint(env)
    if not path.is_file():
        return None, (
            f"No checkpoint: `{path}` is missing. Train one with `radt-lab train configs/{env}-small.yaml` "
            f"and start the lab with `radt-lab serve --env {env} --checkpoint <run>/checkpoints/<step>.pt` "
            f"(or copy it to `{default_checkpoint(env)}`)."
        )
    try:
        return Policy.from_checkpoint(path, expect_env=env), ""
    except (CheckpointError, ValueError) as e:
        return None, f"Checkpoint refused: {e}."


def load_policy(env: str, checkpoint) -> tuple[object | None, str]:
    """The server's policy: (policy, "") or (None, a message saying what is wrong and what to do)."""
    policy, problem = read_policy(env, checkpoint)
    return policy, (f"{problem} The scene works; rollouts are off." if problem else "")


# ----------------------------------------------------------------------------------- session
class Session:
    """One browser tab: its scene, GUI, prompt, policy copy and rollout worker."""

    def __init__(self, lab: "LabServer", client):
        self.lab, self.client = lab, client
        self.env = lab.env
        self.lock = threading.RLock()
        self.scene = make_scene(self.env, client.scene)
        self.scene.build()
        self.scene.set_camera(client.camera)
        self.task = self.scene.default_task()
        self.policy = copy.deepcopy(lab.policy) if lab.policy is not None else None
        # what this tab prompts: the server's checkpoint until the Runs panel loads another
        self.checkpoint_path, self.problem = lab.checkpoint_path, lab.problem
        self.pool = EnvPool(lab.make_env)  # this tab's own envs: tabs roll out side by side
        self.result: RolloutResult | None = None
        self.messages: list[str] = []
        self.timings: list[dict] = []  # per published rollout: request -> path sent (benchmark)
        self.recording = TabRecording(self.env, self.scene.spec.box_dims, lab.recordings_root, client.client_id)
        self._box_gui: list = []
        self.box_inputs: dict[str, dict] = {}  # box name -> its "centre", "size", "remove" GUI handles
        self._next_box = self.task.n_boxes
        self.worker = lab.scheduler.queue(self)  # this tab's jobs, run by the lab's one scheduler
        self._build_gui()
        self.runs = RunsPanel(self, lab.runs)
        self.scene.set_task(self.task, self._on_edit)
        if self.policy is not None:
            self.request_rollout()

    # -- GUI ----------------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.client.gui
        gui.configure_theme(control_width="large")
        if self.lab.exposed:
            gui.add_markdown(f"⚠️ **This lab listens on {self.lab.host}, with no authentication**: anyone who "
                             "can reach the port can drive it. Prefer `--host 127.0.0.1` and an SSH tunnel.")
        self.status = gui.add_markdown(self._status_text())
        # did it re-plan? every prompt change says so: queued, running, done, with its number and time
        self.run_md = gui.add_markdown("no rollout yet")
        with gui.add_folder("What you see", expand_by_default=False):
            gui.add_markdown(legend_text(self.env))
        with gui.add_folder("Prompt"):
            self.goal_text = gui.add_text("Goal", initial_value=self.scene.format_point(self.task.goal))
            self.z_box = gui.add_checkbox("z = 1 (avoid)", initial_value=True,
                                          hint="the avoid success token; 0 asks for a trajectory through a box")
            a0 = float(self.policy.adelta) if self.policy is not None else 0.0
            self.adelta = gui.add_slider("adelta", min=0.0, max=5.0, step=0.1, initial_value=a0,
                                         hint="attention boost on the prompt tokens")
            start = self.task.start if self.task.start is not None else self.task.goal
            self.start_text = gui.add_text("Start", initial_value=self.scene.format_point(start))
            # FetchReach always starts at its home pose: a random start would give identical rollouts
            fixed_start = self.env == "fetch"
            self.random_start = gui.add_checkbox(
                "Random start", initial_value=self.task.start is None and not fixed_start, disabled=fixed_start,
                hint=("FetchReach always starts the arm at its home pose" if fixed_start else
                      "each rollout starts where the env draws from its seed (the Start field is then unused)"))
            self.start_text.disabled = bool(self.random_start.value)
            self.seed = gui.add_number("Seed", initial_value=0, step=1)
            self.n_rollouts = gui.add_slider("Rollouts", min=1, max=MAX_ROLLOUTS, step=1, initial_value=1,
                                             hint="stochastic-start rollouts drawn at once (seeds seed, seed+1, ...)")
            self.run_button = gui.add_button("Run rollout")
            self.reseed_button = gui.add_button("New seed")
        with gui.add_folder("Avoid boxes"):
            self.box_count = gui.add_markdown("")
            self.add_box_button = gui.add_button("Add box")
            if self.env == "cardio":
                self.picker = gui.add_dropdown("Pick avoid state", options=list(self.scene.candidates()))
                self.pick_button = gui.add_button("Add picked state")
                self.pick_button.on_click(self._on_pick)
            self.clear_boxes = gui.add_button("Remove all boxes")
            self.box_folder = gui.add_folder("Boxes")
        with gui.add_folder("Result"):
            self.result_md = gui.add_markdown("no rollout yet")
            self.step_slider = gui.add_slider("Step", min=0, max=1, step=1, initial_value=0)
        self.attention_folder = gui.add_folder("Attention", expand_by_default=True)
        with self.attention_folder:
            self.layer = gui.add_slider("Layer", min=0, max=1, step=1, initial_value=0)
            self.head = gui.add_slider("Head", min=0, max=1, step=1, initial_value=0)
            self.attention_md = gui.add_markdown("")
            self.full_map_button = gui.add_button("Show full map")
            self.full_map = None
        with gui.add_folder("Record", expand_by_default=False):
            self.record_box = gui.add_checkbox("Record session", initial_value=False,
                                               hint=f"each prompt, rollout and attention to {self.lab.recordings_root}/*.rrd and *.mcap")
            self.recordings_md = gui.add_markdown(self.lab.recordings_text())

        user = lambda f: (lambda ev: None if ev.client is None else f(ev))  # noqa: E731 - skip our own .value writes
        self.goal_text.on_update(user(lambda ev: self._edit_point("goal", self.goal_text.value)))
        self.start_text.on_update(user(lambda ev: self._edit_point("start", self.start_text.value)))
        self.random_start.on_update(user(lambda ev: setattr(self.start_text, "disabled", bool(self.random_start.value))))
        for h in (self.z_box, self.adelta, self.random_start, self.seed, self.n_rollouts):
            h.on_update(user(lambda ev: self.request_rollout()))
        self.run_button.on_click(lambda ev: self.request_rollout())
        self.reseed_button.on_click(lambda ev: self._new_seed())
        self.add_box_button.on_click(lambda ev: self._add_box())
        self.clear_boxes.on_click(lambda ev: self.set_boxes(np.zeros((0, self.task.goal.size)), np.zeros((0, self.task.goal.size))))
        self.step_slider.on_update(lambda ev: self._show_step())
        self.layer.on_update(lambda ev: self._show_attention())
        self.head.on_update(lambda ev: self._show_attention())
        self.full_map_button.on_click(lambda ev: self._show_full_map())
        self.record_box.on_update(user(lambda ev: self._toggle_record(self.record_box.value)))
        self._rebuild_box_gui()

    def _status_text(self) -> str:
        head = f"**radt-lab** · {self.env}"
        if self.problem:
            head += f"\n\n⚠️ {self.problem}"
        else:
            head += f" · `{self.checkpoint_path}`"
        if self.messages:
            head += "\n\n" + "\n\n".join(f"⚠️ {m}" for m in self.messages)
        return head

    def say(self, messages: list[str]) -> None:
        """Show messages in this tab (replacing the previous ones) and log them to the terminal."""
        self.messages = list(messages)
        for m in messages:
            log(f"client {self.client.client_id}: {m}")
        self.status.content = self._status_text()

    def _rebuild_box_gui(self) -> None:
        """One folder per box: its centre as text and, where boxes can be resized, its size."""
        for h in self._box_gui:
            h.remove()
        self._box_gui, self.box_inputs = [], {}
        gui = self.client.gui
        k = self.task.goal.size
        with self.box_folder:
            for i, (name, c, w) in enumerate(zip(self.task.names, self.task.centers, self.task.sizes)):
                folder = gui.add_folder(f"box {i}")
                with folder:
                    centre = gui.add_text("Centre" if self.env != "cardio" else "State",
                                          initial_value=self.scene.format_point(c))
                    centre.on_update(self._box_centre_cb(name, centre))
                    inputs = {"centre": centre}
                    if self.scene.resizable:
                        add = gui.add_vector3 if k == 3 else gui.add_vector2
                        inputs["size"] = add("Size", initial_value=tuple(float(v) for v in w), step=0.01)
                        inputs["size"].on_update(self._box_size_cb(name, inputs["size"]))
                    inputs["remove"] = gui.add_button("Remove")
                    inputs["remove"].on_click(self._box_remove_cb(name))
                    self.box_inputs[name] = inputs
                self._box_gui.append(folder)
        self.box_count.content = f"{self.task.n_boxes} box(es) (at most {MAX_BOXES})"

    def _box_centre_cb(self, name, handle):
        def cb(ev):
            if ev.client is None:
                return
            try:
                x = self.scene.parse_point(handle.value, f"box {self.task.names.index(name)} centre")
            except PromptError as e:
                self.say([str(e)])
                return
            self._edit_box(name, centre=x)
        return cb

    def _box_size_cb(self, name, handle):
        def cb(ev):
            if ev.client is None:
                return
            self._edit_box(name, size=np.asarray(handle.value, np.float64), revert=handle)
        return cb

    def _box_remove_cb(self, name):
        def cb(ev):
            with self.lock:
                if name not in self.task.names:
                    return
                i = self.task.names.index(name)
                keep = [j for j in range(self.task.n_boxes) if j != i]
                self._apply(self._with_boxes(self.task.centers[keep], self.task.sizes[keep],
                                             [self.task.names[j] for j in keep]), rebuild=True)
        return cb

    # -- editing the prompt ---------------------------------------------------------------------
    def _with_boxes(self, centers, sizes, names=None) -> Task:
        t = self.task.copy()
        t.centers, t.sizes = np.asarray(centers, np.float64), np.asarray(sizes, np.float64)
        if names is None:
            names = [f"b{self._next_box + i}" for i in range(len(t.centers))]
            self._next_box += len(t.centers)
        t.names = list(names)
        return t

    def _apply(self, task: Task, rebuild: bool = False, run: bool = True, revert=None) -> bool:
        """Check a new prompt; take it (redraw, rollout) or refuse it (message, previous prompt kept)."""
        with self.lock:
            try:
                warnings = check_task(self.scene.spec, task)
            except PromptError as e:
                self.say([f"{e}. The previous prompt stays."])
                if revert is not None:
                    revert()
                self.scene.set_task(self.task, self._on_edit)  # put dragged gizmos back
                return False
            self.task = task
            self.scene.set_task(task, self._on_edit)
            if rebuild:
                self._rebuild_box_gui()
            self.say(warnings)
            if run:
                self.request_rollout()
            return True

    def set_boxes(self, centers, sizes) -> bool:
        """Replace every box at once (the API the tests and "Remove all" use)."""
        return self._apply(self._with_boxes(centers, sizes), rebuild=True)

    def set_goal(self, goal) -> bool:
        t = self.task.copy()
        t.goal = np.asarray(goal, np.float64)
        ok = self._apply(t)
        self.goal_text.value = self.scene.format_point(self.task.goal)
        return ok

    def _edit_point(self, what: str, text: str) -> None:
        try:
            x = self.scene.parse_point(text, what)
        except PromptError as e:
            self.say([str(e)])
            return
        if what == "goal":
            self.set_goal(x)
        else:
            t = self.task.copy()
            t.start = x
            self.random_start.value = False
            self._apply(t)

    def _edit_box(self, name: str, centre=None, size=None, revert=None) -> None:
        with self.lock:
            if name not in self.task.names:
                return
            i = self.task.names.index(name)
            t = self.task.copy()
            if centre is not None:
                t.centers[i] = centre
            if size is not None:
                t.sizes[i] = size
            undo = None
            if revert is not None:
                old = tuple(float(v) for v in self.task.sizes[i])
                undo = lambda: setattr(revert, "value", old)  # noqa: E731
            self._apply(t, revert=undo)

    def _add_box(self) -> None:
        with self.lock:
            try:
                c, w = self.scene.new_box(self.task)
            except PromptError as e:
                self.say([str(e)])
                return
            self._add(c, w)

    def _on_pick(self, ev) -> None:
        with self.lock:
            state = self.scene.candidates().get(self.picker.value)
            if state is not None:
                self._add(state, np.full(state.shape, self.scene.default_size))

    def _add(self, centre, size) -> None:
        self._next_box += 1
        t = self._with_boxes(np.vstack([self.task.centers, centre]), np.vstack([self.task.sizes, size]),
                             self.task.names + [f"b{self._next_box}"])
        self._apply(t, rebuild=True)

    def _on_edit(self, what: str, index: int, x: np.ndarray, phase: str) -> None:
        """A gizmo moved. The prompt changes at the drag's end only: one rollout per drag."""
        if phase != "end":
            return
        t0 = time.perf_counter()
        with self.lock:
            if what == "goal":
                t = self.task.copy()
                t.goal = x
                self.goal_text.value = self.scene.format_point(x)
            else:
                if index >= self.task.n_boxes:
                    return
                t = self.task.copy()
                t.centers[index] = x
                self._refresh_box_text(index, x)
            self._t_edit = t0
            self._apply(t)

    def _refresh_box_text(self, i: int, x) -> None:
        inputs = self.box_inputs.get(self.task.names[i])
        if inputs is not None:
            inputs["centre"].value = self.scene.format_point(x)

    def _new_seed(self) -> None:
        self.seed.value = int(self.seed.value) + MAX_ROLLOUTS
        self.request_rollout()  # a new seed is a new rollout, not only a new number in the field

    def rollout_failed(self, e: Exception) -> None:
        self.run_md.content = f"✖ rollout #{self.worker.generation} failed (see below)"
        self.result_md.content = (f"⚠️ **the rollout failed**: {e}\n\nChange the prompt (or the value "
                                  "named above) and it runs again.")
        self.say([f"rollout failed: {e}"])

    def _checked_inputs(self) -> tuple[int, int, float]:
        """Seed, rollout count and adelta as typed, clamped or refused where they are typed: a value the
        rollout cannot take is set back in the field (and said) instead of failing in the worker."""
        notes = []
        try:
            seed = int(self.seed.value)
        except (TypeError, ValueError, OverflowError):
            seed = -1
        if not 0 <= seed < 2**31:
            notes.append(f"Seed {self.seed.value!r}: expected an integer in [0, 2^31); set to 0")
            seed = 0
            self.seed.value = 0
        n = int(self.n_rollouts.value) if np.isfinite(self.n_rollouts.value) else 1
        if not 1 <= n <= MAX_ROLLOUTS:
            notes.append(f"Rollouts {self.n_rollouts.value!r}: expected 1..{MAX_ROLLOUTS}; clamped")
            n = int(np.clip(n, 1, MAX_ROLLOUTS))
            self.n_rollouts.value = n
        a = float(self.adelta.value)
        if not (np.isfinite(a) and 0.0 <= a <= 5.0):
            keep = float(self.policy.adelta) if np.isfinite(self.policy.adelta) else 0.0
            notes.append(f"adelta {self.adelta.value!r}: expected a number in [0, 5]; kept {keep:g}")
            a = keep
            self.adelta.value = keep
        if notes:
            self.say(notes)
        return seed, n, a

    # -- rollouts -------------------------------------------------------------------------------
    def request_rollout(self) -> int:
        """Queue a rollout of the current prompt; returns its generation (0: none, no policy)."""
        if self.policy is None:
            return 0
        with self.lock:
            t = self.task.copy()
            t.z = 1 if self.z_box.value else 0
            random_start = bool(self.random_start.value)
            if random_start:
                t.start = None
            seed, n, adelta = self._checked_inputs()
            self.run_md.content = f"⏳ rollout #{self.worker.generation + 1}: running ({n} episode(s), seed {seed}) ..."

            job = Job(task=t, seed=seed, n=n, random_start=random_start,
                      adelta=adelta, t_request=getattr(self, "_t_edit", None) or time.perf_counter())
            self._t_edit = None
            return self.worker.submit(job)

    def wait(self, gen: int, timeout: float = 30.0) -> RolloutResult | None:
        """The result of generation `gen` (tests, benchmark); None if it did not finish in time."""
        return self.result if self.worker.wait(gen, timeout) else None

    def rollout_request(self, job: Job) -> Request:
        """This tab's part of a batch (called on the scheduler's thread)."""
        return Request(envs=self.pool.get(self.scene.spec.name, job.n), goal=job.task.goal,
                       avoid_boxes=policy_boxes(self.scene.spec, job.task), z=job.task.z, start=job.task.start,
                       seed=job.seed, attention=True, capture=self.scene.capture)

    def publish(self, gen: int, job: Job, res: RolloutResult) -> None:
        """Draw a finished rollout in this tab (called on the scheduler's thread)."""
        with self.client.atomic():
            self.scene.show_rollouts(res.states, res.lengths, res.costs, body_poses=res.body_poses)
        t_sent = time.perf_counter()
        self.result = res
        self.result_task = job.task
        s = res.summary()
        self.run_md.content = (f"✔ rollout #{gen} done in {t_sent - job.t_request:.2f} s: MNC {s['mnc']:.3f}, "
                               f"success {s['success_rate']:.0%}, z = {res.z}, {len(res.avoid_boxes)} box(es)")
        self.timings.append({"generation": gen, "latency_s": t_sent - job.t_request, "n": job.n})
        self._show_result(res)
        self.recording.add(res)

    def _show_result(self, res: RolloutResult) -> None:
        rows = ["| rollout | seed | steps | cost | MNC | success |", "|---|---|---|---|---|---|"]
        for r in range(res.n):
            rows.append(f"| {r} | {res.seeds[r]} | {res.lengths[r]} | {res.costs[r].sum():.0f} | "
                        f"{res.mnc[r]:.3f} | {'yes' if res.success[r] else 'no'} |")
        s = res.summary()
        rows.append(f"\n**MNC {s['mnc']:.3f} · success {s['success_rate']:.0%}** over {res.n} rollout(s), z = {res.z}")
        self.result_md.content = "\n".join(rows)
        T = int(res.lengths[0])
        self.step_slider.max = max(T, 1)
        self.step_slider.value = T
        if self.env == "cardio":
            self.picker.options = list(self.scene.candidates())
        if res.prompt_attention is not None:
            L, H = res.prompt_attention.shape[1:3]
            self.layer.max, self.head.max = max(L - 1, 1), max(H - 1, 1)
            self.layer.disabled, self.head.disabled = L == 1, H == 1
        self._show_attention()

    def _show_step(self) -> None:
        self.scene.show_step(int(self.step_slider.value))
        self._show_attention()

    def attention_row(self) -> tuple[np.ndarray, list[str], int] | None:
        """Weights of the state token at the chosen step over the prompt tokens, layer/head chosen."""
        res = self.result
        if res is None or res.prompt_attention is None:
            return None
        L, H = res.prompt_attention.shape[1:3]
        # a typed -3 or 99 is clamped, never a negative index that silently picks another head
        layer = int(np.clip(int(self.layer.value), 0, L - 1)) if np.isfinite(self.layer.value) else 0
        head = int(np.clip(int(self.head.value), 0, H - 1)) if np.isfinite(self.head.value) else 0
        t = int(np.clip(self.step_slider.value, 0, max(int(res.lengths[0]) - 1, 0)))
        return res.prompt_attention[t, layer, head], res.prompt_tokens, t

    def _show_attention(self) -> None:
        row = self.attention_row()
        if row is None:
            self.attention_md.content = "no attention yet"
            return
        w, tokens, t = row
        rows = [f"state token s_{t} → prompt (layer {int(self.layer.value)}, head {int(self.head.value)}); "
                f"{np.nansum(w):.0%} of its attention is on the prompt", "", "| token | weight | |", "|---|---|---|"]
        top = np.nanmax(w) if np.isfinite(w).any() else 1.0
        for tok, v in zip(tokens, w):
            bar = "█" * int(round(20 * v / max(top, 1e-9))) if np.isfinite(v) else ""
            rows.append(f"| `{tok}` | {v:.3f} | {bar} |")
        self.attention_md.content = "\n".join(rows)

    def _show_full_map(self) -> None:
        res = self.result
        if res is None or res.prompt_attention is None:
            self.say(["no rollout yet: the full attention map needs one"])
            return
        img = attention_map_image(res.prompt_attention[: int(res.lengths[0])], res.prompt_tokens)
        if self.full_map is None:
            with self.attention_folder:  # under the button that asked for it, not below the Runs panel
                self.full_map = self.client.gui.add_image(img, label="every layer/head: step × prompt token")
        else:
            self.full_map.image = img

    # -- recording ------------------------------------------------------------------------------
    @property
    def recorder(self):
        """The open recorder while the Record toggle is on (lab/recording.py), else None."""
        return self.recording.recorder

    def _toggle_record(self, on: bool) -> None:
        with self.lock:
            if on and not self.recording.active:
                problem = self.recording.start(self.checkpoint_path)
                if problem:
                    self.record_box.value = False
                    self.say([problem])
                    return
                if self.result is not None:
                    self.recording.add(self.result)
            elif not on:
                self.recording.stop()
            self.recordings_md.content = self.lab.recordings_text()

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
            self.adelta.value = float(policy.adelta)
            self.say([])
        log(f"client {self.client.client_id}: now prompting {path}")
        self.request_rollout()
        return True, f"this tab prompts `{path}` (step {policy.step})"

    def close(self) -> None:
        self.runs.close()
        self.worker.stop()
        self.recording.stop()
        self.pool.close()


def legend_text(env: str) -> str:
    """What the picture and the prompt tokens mean, for the page (viser markdown)."""
    from lab.scenes import AGENT_COLOR, BOX_COLOR, GOAL_COLOR, OTHER_PATH_COLOR, PATH_COLOR, PATH_COST_COLOR

    def sw(c):  # a coloured square
        return f"<span style='color:rgb{tuple(c)}'>■</span>"

    scene = {
        "fetch": "the arm's gripper moves in (x, y, z); the gizmos move the goal and each avoid box (a cube)",
        "maze": "the point moves in the U-maze (grey walls are the maze's own, impassable); the gizmos move the "
                "goal and each avoid circle (the policy sees its circumscribing square)",
        "cardio": "each column is a step, each row one of 15 genes (filled: expressed); an avoid box is one state",
    }[env]
    return "\n".join([
        f"{scene}.",
        "",
        f"- {sw(GOAL_COLOR)} goal · {sw(BOX_COLOR)} avoid box · {sw(AGENT_COLOR)} the agent at the chosen step",
        f"- {sw(PATH_COLOR)} path of rollout 0 · {sw(PATH_COST_COLOR)} its steps inside a box (cost 1) · "
        f"{sw(OTHER_PATH_COLOR)} other stochastic-start rollouts",
        "",
        "The prompt the policy reads: **z** (1 = keep out of every box, 0 = a trajectory through one), "
        "**i_b** (the boxes begin), **box[j]** (a box's lower and upper corners), **i_g** (the goal begins), "
        "**goal**, **e** (the prompt ends). The Attention folder shows how much the newest state attends to each.",
        "",
        "MNC: the share of a rollout's steps spent inside a box; success: the goal was reached.",
    ])


def attention_map_image(prompt_attention: np.ndarray, tokens: list[str]) -> np.ndarray:
    """(T, L, H, P) -> an RGB image: one heatmap (steps down, prompt tokens across) per layer and head."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    T, L, H, P = prompt_attention.shape
    fig, axes = plt.subplots(L, H, figsize=(1.0 + 1.6 * H, 0.6 + 1.5 * L), squeeze=False, dpi=80)
    for layer in range(L):
        for head in range(H):
            ax = axes[layer, head]
            ax.imshow(prompt_attention[:, layer, head], aspect="auto", cmap="viridis", vmin=0.0, interpolation="nearest")
            ax.set_title(f"L{layer} H{head}", fontsize=7)
            ax.set_xticks(range(P))
            ax.set_xticklabels(tokens if layer == L - 1 else [], rotation=90, fontsize=6)
            ax.tick_params(axis="y", labelsize=6)
    fig.tight_layout()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img


# ----------------------------------------------------------------------------------- server
class LabServer:
    """The viser server and its sessions. `policy=` and `make_env=` let tests inject stand-ins."""

    def __init__(self, env: str = "fetch", checkpoint=None, host: str = "127.0.0.1", port: int = 8080,
                 recordings_root="recordings", policy=None, make_env: Callable | None = None,
                 runs_interval: float = 3.0):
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


def serve(env: str = "fetch", checkpoint=None, host: str = "127.0.0.1", port: int = 8080,
          recordings_root="recordings", runs_interval: float = 3.0) -> LabServer:
    """Start the lab and return the running LabServer (`radt-lab serve` then waits for Ctrl-C).
    `runs_interval`: seconds between the Runs panel's polls of `recordings_root`."""
    lab = LabServer(env=env, checkpoint=checkpoint, host=host, port=port, recordings_root=recordings_root,
                    runs_interval=runs_interval)
    if port and lab.port != port:
        print(f"radt-lab: port {port} is busy; serving on {lab.port} instead", flush=True)
    if lab.exposed:
        print(f"radt-lab: WARNING: listening on {host}, and the lab has no authentication (viser has none): "
              f"anyone who can reach port {lab.port} can use it. Prefer the default 127.0.0.1 and an SSH tunnel: "
              f"ssh -L {lab.port}:127.0.0.1:{lab.port} HOST", flush=True)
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
