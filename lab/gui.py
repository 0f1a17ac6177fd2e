"""A lab tab's controls and what they show: the status line, the Prompt, Avoid boxes, Result,
Attention and Record folders (the Runs folder is lab/runs_panel.py).

`TabGui(tab)` builds them in the tab's viser GUI and hands every user edit to the tab
(lab.app.Session): `edit_point`, `edit_box`, `remove_box`, `add_box`, `add_picked`, `set_boxes`,
`request_rollout`, `new_seed`, `toggle_record`. The tab calls back the `show_*` methods with what
to draw. Which prompt is taken, and when a rollout runs, is the tab's to decide, not the GUI's.
"""

from __future__ import annotations

import numpy as np

from lab.prompt import (
    ACTION_GAIN_RANGE,
    ADELTA_RANGE,
    MAX_ROLLOUTS,
    Z_GUIDANCE_RANGE,
    RolloutInputs,
    bounded_text,
    check_inputs,
)
from lab.rollout import has_attention, policy_label
from lab.scenes import (
    GHOST_COLORS,
    GHOST_NAMES,
    MAX_BOXES,
    PATH_COLOR,
    PromptError,
    box_label,
    read_defaults,
    scene_class,
)
from radt.envs import spec as env_spec


def from_user(f):
    """An on_update callback that skips the events of our own `.value` writes (they carry no client)."""
    return lambda ev: None if ev.client is None else f(ev)


class TabGui:
    """The tab's GUI handles, by the names the tests and scripts read (`tab.gui.seed`, ...)."""

    def __init__(self, tab):
        self.tab = tab
        self._box_gui: list = []
        self.box_inputs: dict[str, dict] = {}  # box name -> its "centre", "size", "remove" GUI handles
        self.step_pinned = False  # the user chose a step before the end: new rollouts keep showing it
        self._build()
        self._connect()
        self.rebuild_boxes()
        self.show_policy()

    def _build(self) -> None:
        tab, scene, task = self.tab, self.tab.scene, self.tab.prompt.task
        gui = tab.client.gui
        gui.configure_theme(control_width="large")
        if tab.lab.exposed:
            gui.add_markdown(
                f"⚠️ **This lab listens on {tab.lab.host}, with no authentication**: anyone who "
                "can reach the port can drive it. Prefer `--host 127.0.0.1` and an SSH tunnel."
            )
        self.status = gui.add_markdown(self.status_text())
        self.story_md = gui.add_markdown(story_text(tab.env))  # what the task is, in words
        # did it re-plan? every prompt change says so: queued, running, done, with its number and time
        self.run_md = gui.add_markdown("no rollout yet")
        self.verdict_md = gui.add_markdown("")  # the rollout against its counterfactuals, in one line
        self.rec_md = gui.add_markdown("")  # the REC mark while recording: files and their growing size
        with gui.add_folder("What you see", expand_by_default=False):
            gui.add_markdown(legend_text(tab.env))
        with gui.add_folder("Prompt"):
            self.goal_text = gui.add_text("Goal", initial_value=scene.format_point(task.goal))
            self.z_box = gui.add_checkbox("z = 1 (avoid)", initial_value=True, hint=Z_HINT)
            a0 = float(tab.policy.adelta) if tab.policy is not None else 0.0
            self.adelta = gui.add_slider(
                "adelta", min=ADELTA_RANGE[0], max=ADELTA_RANGE[1], step=0.1, initial_value=a0, hint=ADELTA_HINT
            )
            self.z_guidance = gui.add_slider(
                "z-guidance",
                min=Z_GUIDANCE_RANGE[0],
                max=Z_GUIDANCE_RANGE[1],
                step=0.5,
                initial_value=tab.trained_z_guidance(),
                hint=Z_GUIDANCE_HINT,
            )
            self.action_gain = gui.add_slider(
                "action gain",
                min=ACTION_GAIN_RANGE[0],
                max=ACTION_GAIN_RANGE[1],
                step=0.25,
                initial_value=tab.trained_action_gain(),
                hint=ACTION_GAIN_HINT,
            )
            start = task.start if task.start is not None else task.goal
            self.start_text = gui.add_text("Start", initial_value=scene.format_point(start))
            # FetchReach always starts at its home pose: a random start would give identical rollouts
            fixed_start = env_spec(tab.env).fixed_start
            self.random_start = gui.add_checkbox(
                "Random start",
                initial_value=task.start is None and not fixed_start,
                disabled=fixed_start,
                hint=(
                    "FetchReach always starts the arm at its home pose"
                    if fixed_start
                    else "each rollout starts where the env draws from its seed (the Start field is then unused)"
                ),
            )
            self.start_text.disabled = bool(self.random_start.value)
            # the seed scripts/lab_defaults.py measured the default with (cardio's transitions are stochastic)
            self.seed = gui.add_number("Seed", initial_value=int((read_defaults(tab.env) or {}).get("seed", 0)), step=1)
            self.n_rollouts = gui.add_slider(
                "Rollouts",
                min=1,
                max=MAX_ROLLOUTS,
                step=1,
                initial_value=1,
                hint="stochastic-start rollouts drawn at once (seeds seed, seed+1, ...)",
            )
            self.counterfactual_box = gui.add_checkbox(
                "Counterfactuals",
                initial_value=True,
                hint="also roll out the same start and seed under the other z and under the goal alone (no avoid "
                "token), in the same batch, drawn as ghost paths",
            )
            # ours, beyond the paper (radt.plan): shown where a plan graph ships beside the checkpoint
            self.plan_box = gui.add_checkbox(
                "Plan waypoints",
                initial_value=False,
                disabled=tab.plan_graph_path() is None,
                hint="ours, beyond the paper: prompt the policy with waypoints planned over a graph of the "
                "data's own states, around the avoid boxes (radt/plan.py; the plan-graph.npz beside the "
                "checkpoint), drawn as small spheres",
            )
            self.run_button = gui.add_button("Run rollout")
            self.reseed_button = gui.add_button("New seed")
        with gui.add_folder("View"):
            self.view_buttons = gui.add_button_group(
                "Camera", options=["task", "top", "side"], hint="task: start, goal and boxes framed"
            )
            self.robot = None
            if hasattr(scene, "show_robot"):
                self.robot = gui.add_dropdown(
                    "Robot",
                    options=list(scene.robot_opacity),
                    initial_value="translucent",
                    hint="the arm drawn solid, translucent (the task shows through) or hidden",
                )
                scene.show_robot("translucent")
        with gui.add_folder("Avoid boxes"):
            self.box_count = gui.add_markdown("")
            self.add_box_button = gui.add_button("Add box")
            if hasattr(scene, "candidates"):  # a scene of discrete states offers its likeliest ones (cardio)
                self.picker = gui.add_dropdown("Pick avoid state", options=list(scene.candidates()))
                self.pick_button = gui.add_button("Add picked state")
                self.pick_button.on_click(lambda ev: tab.add_picked(self.picker.value))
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
            self.record_box = gui.add_checkbox(
                "Record session",
                initial_value=False,
                hint=f"each prompt, rollout and attention to {tab.lab.recordings_root}/*.rrd and *.mcap",
            )
            self.recordings_md = gui.add_markdown(tab.lab.recordings_text())

    def _connect(self) -> None:
        tab = self.tab
        self.goal_text.on_update(from_user(lambda ev: self._typed_point("goal", self.goal_text)))
        self.start_text.on_update(from_user(lambda ev: self._typed_point("start", self.start_text)))
        self.random_start.on_update(
            from_user(lambda ev: setattr(self.start_text, "disabled", bool(self.random_start.value)))
        )
        for h in (
            self.z_box,
            self.adelta,
            self.z_guidance,
            self.action_gain,
            self.random_start,
            self.seed,
            self.n_rollouts,
            self.counterfactual_box,
            self.plan_box,
        ):
            h.on_update(from_user(lambda ev: tab.request_rollout()))
        self.view_buttons.on_click(
            lambda ev: tab.scene.set_camera(ev.client.camera, str(ev.target.value)) if ev.client is not None else None
        )
        if self.robot is not None:
            self.robot.on_update(from_user(lambda ev: tab.scene.show_robot(str(self.robot.value))))
        self.run_button.on_click(lambda ev: tab.request_rollout())
        self.reseed_button.on_click(lambda ev: tab.new_seed())
        self.add_box_button.on_click(lambda ev: tab.add_box())
        k = tab.prompt.task.goal.size
        self.clear_boxes.on_click(lambda ev: tab.set_boxes(np.zeros((0, k)), np.zeros((0, k))))
        self.step_slider.on_update(lambda ev: self._step_moved(ev))
        self.layer.on_update(lambda ev: self.show_attention())
        self.head.on_update(lambda ev: self.show_attention())
        self.full_map_button.on_click(lambda ev: self.show_full_map())
        self.record_box.on_update(from_user(lambda ev: tab.toggle_record(self.record_box.value)))

    # -- the prompt's fields --------------------------------------------------------------------
    def _typed_point(self, what: str, handle) -> None:
        """The goal or start as typed: refused unread when longer than any point can be (the field
        is set back, so a 20 MB paste is neither parsed nor logged nor sent back), else the tab's."""
        task = self.tab.prompt.task
        try:
            text = bounded_text(handle.value, what)
        except PromptError as e:
            keep = task.goal if what == "goal" else (task.start if task.start is not None else task.goal)
            handle.value = self.tab.scene.format_point(keep)
            self.tab.say([str(e)])
            return
        self.tab.edit_point(what, text)

    def baseline(self):
        """The tab's policy when it is a paper baseline (lab.rollout.BaselinePolicy), else None."""
        p = self.tab.policy
        return p if p is not None and not has_attention(p) else None

    def show_policy(self) -> None:
        """What the prompt's fields mean for the tab's policy: a baseline reads neither z nor adelta,
        so they are disabled, and say so, rather than looking as if they changed something."""
        b = self.baseline()
        self.z_box.disabled = self.adelta.disabled = self.z_guidance.disabled = b is not None
        discrete = env_spec(self.tab.env).discrete
        self.action_gain.disabled = b is not None or discrete
        self.action_gain.hint = (
            f"does nothing here: a {b.name} baseline decodes its own actions"
            if b is not None
            else f"does nothing here: {self.tab.env}'s actions are discrete"
            if discrete
            else ACTION_GAIN_HINT
        )
        self.z_guidance.hint = (
            Z_GUIDANCE_HINT if b is None else f"does nothing here: a {b.name} baseline has no avoid token z to flip"
        )
        self.z_box.hint = Z_HINT if b is None else f"does nothing here: a {b.name} baseline has no avoid token z"
        self.adelta.hint = (
            ADELTA_HINT
            if b is None
            else f"does nothing here: a {b.name} baseline is an MLP, with no attention to boost"
        )
        res = self.tab.result
        if b is not None:
            self.layer.disabled = self.head.disabled = True
        elif res is not None and res.prompt_attention is not None:  # back on RADT: as its last rollout set them
            L, H = res.prompt_attention.shape[1:3]
            self.layer.disabled, self.head.disabled = L == 1, H == 1
        else:
            self.layer.disabled = self.head.disabled = False
        self.show_attention()

    def status_text(self) -> str:
        tab = self.tab
        head = f"**radt-lab** · {tab.env}"
        if tab.problem:
            head += f"\n\n⚠️ {tab.problem}"
        else:
            label = policy_label(tab.policy)
            head += f" · `{tab.checkpoint_path}`" + (f" · {label}" if label else "")
        b = self.baseline()
        if b is not None and not tab.problem:
            head += (
                f"\n\n{b.name} is a paper baseline: an MLP whose state holds {b.regions} avoid region(s), "
                "each by its centre only (not its size); it reads no z and has no adelta or attention"
            )
            if b.env_kwargs.get("impassable"):
                head += "; trained among solid regions, it rolls out among solid regions"
            res = tab.result
            if res is not None and res.switched is not None:
                steps = np.asarray(res.lengths, np.float64)
                share = float((res.switched * steps).sum() / max(steps.sum(), 1.0))
                head += f"\n\nRbSL's recovery policy was switched in on {share:.0%} of the last rollout's steps" + (
                    f" (over its {res.n} rollouts)" if res.n > 1 else ""
                )
        if tab.messages:
            head += "\n\n" + "\n\n".join(f"⚠️ {m}" for m in tab.messages)
        return head

    def show_status(self) -> None:
        self.status.content = self.status_text()

    def read_rollout_inputs(
        self, trained_adelta: float, trained_z_guidance: float = 0.0, trained_action_gain: float = 1.0
    ) -> RolloutInputs:
        """Seed, rollout count, adelta, z-guidance and action gain for a job (lab.prompt.check_inputs);
        a replaced value is shown back in its field."""
        inputs = check_inputs(
            self.seed.value,
            self.n_rollouts.value,
            self.adelta.value,
            trained_adelta,
            self.z_guidance.value,
            trained_z_guidance,
            self.action_gain.value,
            trained_action_gain,
        )
        for field, handle, value in (
            ("seed", self.seed, inputs.seed),
            ("n", self.n_rollouts, inputs.n),
            ("adelta", self.adelta, inputs.adelta),
            ("z_guidance", self.z_guidance, inputs.z_guidance),
            ("action_gain", self.action_gain, inputs.action_gain),
        ):
            if field in inputs.notes:
                handle.value = value
        return inputs

    def rebuild_boxes(self) -> None:
        """One folder per box: its centre as text and, where boxes can be resized, its size."""
        tab, scene, task = self.tab, self.tab.scene, self.tab.prompt.task
        for h in self._box_gui:
            h.remove()
        self._box_gui, self.box_inputs = [], {}
        gui = tab.client.gui
        k = task.goal.size
        with self.box_folder:
            for i, (name, c, w) in enumerate(zip(task.names, task.centers, task.sizes)):
                folder = gui.add_folder(box_label(i))  # the scene's label and the prompt's token box[i]
                with folder:
                    centre = gui.add_text(scene.centre_label, initial_value=scene.format_point(c))
                    centre.on_update(self._box_centre_cb(name, centre))
                    inputs = {"centre": centre}
                    if scene.resizable:
                        add = gui.add_vector3 if k == 3 else gui.add_vector2
                        inputs["size"] = add("Size", initial_value=tuple(float(v) for v in w), step=0.01)
                        inputs["size"].on_update(self._box_size_cb(name, inputs["size"]))
                    inputs["remove"] = gui.add_button("Remove")
                    inputs["remove"].on_click(lambda ev, name=name: tab.remove_box(name))
                    self.box_inputs[name] = inputs
                self._box_gui.append(folder)
        self.box_count.content = f"{task.n_boxes} box(es) (at most {MAX_BOXES})"

    def _box_centre_cb(self, name, handle):
        tab = self.tab

        @from_user
        def cb(ev):
            if name not in tab.prompt.task.names:
                return
            i = tab.prompt.task.names.index(name)
            try:
                x = tab.scene.parse_point(
                    bounded_text(handle.value, f"{box_label(i)} centre"), f"{box_label(i)} centre"
                )
            except PromptError as e:
                handle.value = tab.scene.format_point(tab.prompt.task.centers[i])
                tab.say([str(e)])
                return
            tab.edit_box(name, centre=x)

        return cb

    def _box_size_cb(self, name, handle):
        return from_user(lambda ev: self.tab.edit_box(name, size=np.asarray(handle.value, np.float64), revert=handle))

    def show_box_centre(self, name: str, x) -> None:
        inputs = self.box_inputs.get(name)
        if inputs is not None:
            inputs["centre"].value = self.tab.scene.format_point(x)

    # -- the rollout's result ---------------------------------------------------------------------
    def show_queued(self, gen: int, n: int, seed: int) -> None:
        self.run_md.content = f"⏳ rollout #{gen}: running ({n} episode(s), seed {seed}) ..."

    def show_done(self, gen: int, latency_s: float, res, counterfactuals=()) -> None:
        s = res.summary()
        self.run_md.content = (
            f"✔ rollout #{gen} done in {latency_s:.2f} s: MNC {s['mnc']:.3f}, "
            f"success {s['success_rate']:.0%}, z = {res.z}, {len(res.avoid_boxes)} box(es)"
        )
        self.verdict_md.content = verdict_text(self.tab.env, res, list(counterfactuals))

    def show_recording(self) -> None:
        """The REC mark while the Record toggle is on: the files being written and their size now."""
        rec = self.tab.recorder
        self.recordings_md.content = self.tab.lab.recordings_text()
        if rec is None:
            self.rec_md.content = ""
            return
        files = []
        for p in rec.paths:
            try:
                size = p.stat().st_size
            except OSError:
                size = 0
            files.append(f"`{p.name}` {size / 1024:.0f} KB")
        n = self.tab.recording.episodes
        self.rec_md.content = (
            f"<span style='color:rgb(220, 30, 30)'>●</span> **REC** · {' · '.join(files)} · {n} rollout(s) recorded"
        )

    def show_not_run(self, why: str) -> None:
        """A prompt the tab keeps but cannot roll out (lab.scenes.check_fits_policy)."""
        drawn = "; the path shown is an earlier prompt's" if self.tab.result is not None else ""
        self.run_md.content = f"✖ {why}{drawn}"

    def show_failed(self, gen: int, e: Exception) -> None:
        self.run_md.content = f"✖ rollout #{gen} failed (see below)"
        self.result_md.content = (
            f"⚠️ **the rollout failed**: {e}\n\nChange the prompt (or the value named above) and it runs again."
        )

    def show_result(self, res) -> None:
        rows = ["| rollout | seed | steps | cost | MNC | success |", "|---|---|---|---|---|---|"]
        for r in range(res.n):
            rows.append(
                f"| {r} | {res.seeds[r]} | {res.lengths[r]} | {res.costs[r].sum():.0f} | "
                f"{res.mnc[r]:.3f} | {'yes' if res.success[r] else 'no'} |"
            )
        s = res.summary()
        rows.append(f"\n**MNC {s['mnc']:.3f} · success {s['success_rate']:.0%}** over {res.n} rollout(s), z = {res.z}")
        self.result_md.content = "\n".join(rows)
        T = int(res.lengths[0])
        # the step the user chose stays chosen (clamped to the new rollout); else the new rollout's end
        chosen = min(int(self.step_slider.value), T) if self.step_pinned else T
        self.step_slider.max = max(T, 1)
        self.step_slider.value = chosen
        if chosen != T:
            self.tab.scene.show_step(chosen)
        if hasattr(self.tab.scene, "candidates"):
            self.picker.options = list(self.tab.scene.candidates())
        if res.prompt_attention is not None:
            L, H = res.prompt_attention.shape[1:3]
            self.layer.max, self.head.max = max(L - 1, 1), max(H - 1, 1)
            self.layer.disabled, self.head.disabled = L == 1, H == 1
        else:  # a baseline's rollout: no layers, no heads
            self.layer.disabled = self.head.disabled = True
        self.show_attention()

    def _step_moved(self, ev) -> None:
        if ev.client is not None:  # the user's choice (not our own write): kept over new rollouts, unless the end
            self.step_pinned = int(self.step_slider.value) < int(self.step_slider.max)
        self.show_step()

    def show_step(self) -> None:
        self.tab.scene.show_step(int(self.step_slider.value))
        self.show_attention()

    def attention_row(self) -> tuple[np.ndarray, list[str], int] | None:
        """Weights of the state token at the chosen step over the prompt tokens, layer/head chosen."""
        res = self.tab.result
        if res is None or res.prompt_attention is None:
            return None
        L, H = res.prompt_attention.shape[1:3]
        # a typed -3 or 99 is clamped, never a negative index that silently picks another head
        layer = int(np.clip(int(self.layer.value), 0, L - 1)) if np.isfinite(self.layer.value) else 0
        head = int(np.clip(int(self.head.value), 0, H - 1)) if np.isfinite(self.head.value) else 0
        t = int(np.clip(self.step_slider.value, 0, max(int(res.lengths[0]) - 1, 0)))
        return res.prompt_attention[t, layer, head], res.prompt_tokens, t

    def show_attention(self) -> None:
        row = self.attention_row()
        if row is None:
            b = self.baseline()
            self.attention_md.content = (
                "no attention yet"
                if b is None
                else f"a baseline MLP has no attention: {b.name} reads the state and each avoid "
                "region's centre, not a prompt of tokens"
            )
            return
        w, tokens, t = row
        rows = [
            f"state token s_{t} → prompt (layer {int(self.layer.value)}, head {int(self.head.value)}); "
            f"{np.nansum(w):.0%} of its attention is on the prompt. Bars on one scale for every "
            "token and step: each █ is 5% of the attention, a full bar all of it",
            "",
            "| token | weight | |",
            "|---|---|---|",
        ]
        for tok, v in zip(tokens, w):
            bar = ("█" * int(round(20 * float(np.clip(v, 0.0, 1.0)))) or "·") if np.isfinite(v) else ""
            rows.append(f"| `{tok}` | {v:.3f} | {bar} |")
        self.attention_md.content = "\n".join(rows)

    def show_full_map(self) -> None:
        res = self.tab.result
        if res is None or res.prompt_attention is None:
            b = self.baseline()
            self.tab.say(
                [
                    "no rollout yet: the full attention map needs one"
                    if b is None
                    else f"a baseline MLP has no attention: the {b.name} policy has no map to show"
                ]
            )
            return
        img = attention_map_image(res.prompt_attention[: int(res.lengths[0])], res.prompt_tokens)
        if self.full_map is None:
            with self.attention_folder:  # under the button that asked for it, not below the Runs panel
                self.full_map = self.tab.client.gui.add_image(img, label="every layer/head: step × prompt token")
        else:
            self.full_map.image = img


Z_HINT = "the avoid success token; 0 asks for a trajectory through a box"
ADELTA_HINT = "attention boost on the prompt tokens"
Z_GUIDANCE_HINT = (
    "ours, beyond the paper: decode each rollout with an avoid box also with z flipped and act on "
    "x + w (x - x flipped), pushing away from what z = 0 would do (0: the paper's decoding; the "
    "checkpoint's own value is the default)"
)

ACTION_GAIN_HINT = (
    "ours, beyond the paper: continuous actions multiplied by this and clipped; the paper's MSE head "
    "regresses the random data's mean action, which points the goal's way at a fraction of full speed "
    "(1: the paper's decoding; the checkpoint's own value is the default)"
)


def swatch(c) -> str:
    """A coloured square for the page's text (viser markdown takes inline HTML)."""
    return f"<span style='color:rgb{tuple(int(v) for v in c)}'>■</span>"


def legend_text(env: str) -> str:
    """What the picture and the prompt tokens mean, for the page (viser markdown)."""
    from lab.scenes import (
        AGENT_COLOR,
        BOX_COLOR,
        GOAL_COLOR,
        OTHER_PATH_COLOR,
        PATH_COLOR,
        PATH_COST_COLOR,
        START_COLOR,
    )

    sw = swatch
    scene = scene_class(env).legend
    ghosts = " · ".join(f"{sw(GHOST_COLORS[k])} {GHOST_NAMES[k]}" for k in ("z = 0", "no avoid token"))
    return "\n".join(
        [
            f"{scene}.",
            "",
            f"- {sw(START_COLOR)} start · {sw(GOAL_COLOR)} goal (its sphere: where the goal counts as reached) · "
            f"{sw(BOX_COLOR)} avoid box · {sw(AGENT_COLOR)} the agent at the chosen step",
            f"- {sw(PATH_COLOR)} path of rollout 0 · {sw(PATH_COST_COLOR)} its steps inside a box (cost 1) · "
            f"{sw(OTHER_PATH_COLOR)} other stochastic-start rollouts",
            f"- counterfactuals, the same start and seed under another prompt (thinner): {ghosts}",
            "",
            "The prompt the policy reads: **z** (1 = keep out of every box, 0 = a trajectory through one), "
            "**i_b** (the boxes begin), **box[j]** (a box's lower and upper corners; box j in the scene and the "
            "panel), **i_g** (the goal begins), **goal**, **e** (the prompt ends). The Attention folder shows how "
            "much the newest state attends to each.",
            "",
            "MNC: the share of a rollout's steps spent inside a box; success: the goal was reached.",
        ]
    )


def story_text(env: str) -> str:
    """The default task in words: the measured one (lab/scenes/defaults.json) or the env's own."""
    entry = read_defaults(env) or {}
    return (entry.get("story") or scene_class(env).story).replace("The task", "**The task**", 1)


def verdict_text(env: str, res, counterfactuals: list) -> str:
    """One line: where the rollout went against its counterfactuals (lab.rollout.counterfactuals),
    by the steps each spent inside a box (the cost) and whether it reached the goal."""
    n_boxes = len(res.avoid_boxes)
    if not n_boxes and not counterfactuals:
        return ""
    words = scene_class(env)
    thing = words.avoid_noun or ("the box" if n_boxes == 1 else "the boxes")

    def said(r) -> str:
        T = int(r.lengths[0])
        k = int(np.count_nonzero(r.costs[0, :T] > 0))
        where = f"stayed out of {thing} ({T} steps)" if k == 0 else f"spent {k} of {T} steps in {thing}"
        return f"{where}, {'reached the goal' if r.success[0] else 'did not reach the goal'}"

    me = words.avoid_prompt_noun or ("the box prompt" if res.z == 1 else "the z = 0 prompt")
    parts = [f"{swatch(PATH_COLOR)} **{me}** {said(res)}"]
    for c in counterfactuals:
        parts.append(
            f"{swatch(GHOST_COLORS.get(c.prompt, (128, 128, 128)))} **{GHOST_NAMES.get(c.prompt, c.prompt)}** {said(c)}"
        )
    return "; ".join(parts)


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
            ax.imshow(
                prompt_attention[:, layer, head], aspect="auto", cmap="viridis", vmin=0.0, interpolation="nearest"
            )
            ax.set_title(f"L{layer} H{head}", fontsize=7)
            ax.set_xticks(range(P))
            ax.set_xticklabels(tokens if layer == L - 1 else [], rotation=90, fontsize=6)
            ax.tick_params(axis="y", labelsize=6)
    fig.tight_layout()
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    plt.close(fig)
    return img
