"""The lab's Runs panel: the runs under the recordings root, their curves, their checkpoints, their
recordings, in every tab.

One `RunsWatcher` per server polls `radt.tracking.list_runs(root)` in a background thread (cheap: it
reads only status.json, chosen.json and the tail of metrics.jsonl) and tells each tab's `RunsPanel`
when a row changed, so a run that is training moves forward on the page by itself.

A tab's panel shows one selected run (and optionally a second to compare with) as uPlot charts:
loss parts, learning rate, and MNC/SR of each checkpoint. Choosing one of the selected run's
checkpoints makes it the policy of that tab only (`Session.load_checkpoint`); a file that does not
load is a message and the tab keeps its policy. Only runs of the lab's env are offered: a maze
checkpoint cannot answer a fetch prompt. The run's .rrd/.mcap recordings open in `lab.replay` on a
free port; a tab has at most one replay server.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

import numpy as np

from lab.log import log

NONE_RUN = "(no runs of this env yet)"
NO_COMPARE = "(none)"
PICK_CHECKPOINT = "(pick a checkpoint to prompt it)"
NO_RECORDINGS = "(no recordings in this run)"
STATE_MARK = {"running": "▶ running", "finished": "✔ finished", "crashed": "✖ crashed",
              "interrupted": "⏸ interrupted", "new": "new"}
# run A's colours; run B (compare) is drawn in the same colours, dashed
COLOURS = {"loss": "#1f77b4", "action_loss": "#ff7f0e", "avoid_loss": "#2ca02c", "lr": "#9467bd",
           "mnc": "#d62728", "success_rate": "#17becf", "mnc_z0": "#ff9896", "mnc_no_avoid": "#7f7f7f"}
DASH_B = (6.0, 4.0)


# ----------------------------------------------------------------------------------- watcher
class RunsWatcher:
    """`list_runs(root)` now and then every `interval` s in a daemon thread; every listener gets each
    poll's rows (a panel redraws only what changed, and looks for new recordings, which no row
    shows). `rows` and `error` ("" or why the root cannot be listed) are the latest poll's."""

    def __init__(self, root, interval: float = 3.0):
        if not interval > 0:
            raise ValueError(f"runs refresh interval {interval!r}: expected seconds > 0")
        self.root, self.interval = Path(root), float(interval)
        self.rows: list[dict] = []
        self.error = ""
        self._listeners: list[Callable[[list[dict]], None]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.refresh()
        self._thread = threading.Thread(target=self._loop, name="radt-lab runs watcher", daemon=True)
        self._thread.start()

    def refresh(self) -> bool:
        """Poll once and tell the listeners; True when the rows changed."""
        from radt.tracking import list_runs

        try:
            rows, error = list_runs(self.root), ""
        except FileNotFoundError:
            rows, error = [], f"no runs root `{self.root}` yet: `radt-lab train CONFIG` makes runs there"
        except Exception as e:  # noqa: BLE001 - a half-written folder must not stop the polling
            rows, error = self.rows, f"listing `{self.root}` failed: {type(e).__name__}: {e}"
        with self._lock:
            changed = rows != self.rows or error != self.error
            self.rows, self.error = rows, error
            listeners = list(self._listeners)
        for fn in listeners:
            try:
                fn(rows)
            except Exception as e:  # noqa: BLE001 - one tab's failure is not the others'
                log(f"runs panel update failed: {type(e).__name__}: {e}")
        return changed

    def subscribe(self, fn: Callable[[list[dict]], None]) -> None:
        with self._lock:
            self._listeners.append(fn)

    def unsubscribe(self, fn) -> None:
        with self._lock:
            if fn in self._listeners:
                self._listeners.remove(fn)

    def _loop(self) -> None:
        while not self._stop.wait(self.interval):
            self.refresh()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


# ----------------------------------------------------------------------------------- formatting
def _pct(v) -> str:
    return "–" if v is None else f"{v:.0%}"


def _cell(v, fmt: str = ".3f") -> str:
    return "–" if v is None else format(v, fmt)


def runs_table(rows: list[dict], what: str = "runs") -> str:
    """Runs as a markdown table: state, progress, and the chosen checkpoint's MNC and SR. A sweep's
    trials come after the other runs, as a group under the sweep's name, ranked as `radt-lab runs
    compare SWEEP` ranks them (the selection rule applied again and again)."""
    from radt.tracking import rank_by_selection

    if not rows:
        return f"no {what} yet"

    def line(r: dict, rank: str = "") -> str:
        name = r["name"] if r["env"] else f"{r['name']} (env unknown)"
        step = f"{r['step'] or 0}/{r['total_steps']}" if r["total_steps"] else str(r["step"] or 0)
        return (f"| {rank}{name} | {STATE_MARK.get(r['state'], r['state'])} | {step} | {_cell(r['mnc'])} | "
                f"{_pct(r['success_rate'])} |")

    lines = ["| run | state | step | MNC | SR |", "|---|---|---|---|---|"]
    sweeps: dict[str, list[dict]] = {}
    for r in rows:
        if r.get("sweep"):
            sweeps.setdefault(r["sweep"], []).append(r)
        else:
            lines.append(line(r))
    for name, trials in sweeps.items():
        lines.append(f"| **sweep {name}**: {len(trials)} trials, best first | | | | |")
        lines += [line(trials[j], f"#{k + 1} ") for k, j in enumerate(rank_by_selection(trials))]
    return "\n".join(lines)


def run_detail(row: dict) -> str:
    parts = [f"**{row['name']}** · {row['preset'] or row['env']} · seed {row['seed']} · "
             f"{STATE_MARK.get(row['state'], row['state'])} at step {row['step'] or 0}"
             + (f" of {row['total_steps']}" if row["total_steps"] else "")]
    if row["wall_time"] is not None:
        parts[0] += f" · {row['wall_time'] / 60:.1f} min"
    if row["chosen_step"] is not None:
        parts.append(f"chosen: step {row['chosen_step']} (MNC {_cell(row['mnc'])}, SR {_pct(row['success_rate'])})")
    if row.get("error"):
        parts.append(f"⚠️ {row['error']}")
    return "\n\n".join(parts)


def checkpoint_entries(run) -> dict[str, str]:
    """{dropdown label: path} of a run's checkpoints, oldest first, then model.pt (the chosen one's copy)."""
    from radt import tracking

    out = {}
    for c in tracking.checkpoints(run):
        label = f"step {c['step']} · MNC {_cell(c['mnc'])} · SR {_pct(c['success_rate'])}"
        out[label + (" ★" if c["chosen"] else "")] = c["path"]
    model = Path(run) / "model.pt"
    if model.is_file():
        out["model.pt (the chosen checkpoint)"] = str(model)
    return out


def overlay(columns: list[tuple[np.ndarray, list[np.ndarray]]]) -> tuple[np.ndarray, ...]:
    """Series of several runs on one x axis for uPlot: (x, run 0's ys..., run 1's ys...), x the union
    of the runs' steps and NaN where a run has no point there (uPlot draws across it)."""
    xs = [np.asarray(x, np.float64) for x, _ in columns]
    x = np.unique(np.concatenate(xs)) if xs else np.zeros(0)
    out = [x]
    for xr, ys in zip(xs, (ys for _, ys in columns)):
        at = np.searchsorted(x, xr)
        for y in ys:
            col = np.full(len(x), np.nan)
            col[at] = y
            out.append(col)
    return tuple(out)


SHORT = {"loss": "loss", "action_loss": "action", "avoid_loss": "avoid", "lr": "lr", "mnc": "MNC",
         "success_rate": "SR", "mnc_z0": "MNC z=0", "mnc_no_avoid": "MNC no box"}
# uPlot's x defaults to time (seconds since 1970); ours is the training step. The eval chart has MNC
# on the left, from 0 to a little over its largest value (set per draw: uPlot's auto range of all
# zeros is 0..100), and SR on the right, always 0..1.
STEP_X = {"x": {"time": False}}


def eval_scales(mnc: list[np.ndarray]) -> dict:
    top = max((float(np.nanmax(m)) for m in mnc if np.isfinite(m).any()), default=0.0)
    return {**STEP_X, "mnc": {"auto": False, "range": (0.0, max(1.15 * top, 0.05))},
            "sr": {"auto": False, "range": (0.0, 1.0)}}


EVAL_AXES = ({}, {"scale": "mnc", "label": "MNC"},
             {"scale": "sr", "side": 1, "label": "SR", "grid": {"show": False}})


def eval_axes(keys) -> tuple:
    """MNC on the left; SR on the right only where an SR series is drawn (an axis on a scale no series
    uses takes the left axis' place in uPlot: the gate chart lost its MNC axis that way)."""
    return EVAL_AXES if "success_rate" in keys else EVAL_AXES[:2]


def step_scale(x: np.ndarray) -> dict:
    """The x scale: the training step; with a single step a range around it, since uPlot draws nothing
    on a zero-width x range (a run's first checkpoint was an empty chart)."""
    x = np.asarray(x, np.float64)
    if len(x) and np.nanmin(x) == np.nanmax(x):
        pad = max(abs(float(x[0])) * 0.1, 1.0)
        return {"x": {"time": False, "auto": False, "range": (float(x[0]) - pad, float(x[0]) + pad)}}
    return STEP_X


def _series(key: str, second: bool, kind: str) -> dict:
    s = {"label": SHORT[key] + (" B" if second else ""), "stroke": COLOURS[key], "width": 1.5,
         "points": {"show": kind == "eval", "size": 6}}
    if kind == "eval":
        s["scale"] = "sr" if key == "success_rate" else "mnc"
    if second:
        s["dash"] = DASH_B
    return s


def power_of_ten(ys: list[np.ndarray]) -> int:
    """The exponent that brings the largest |y| into [1, 10): uPlot's ticks print 3e-4 as 0."""
    finite = np.concatenate([np.abs(y[np.isfinite(y)]) for y in ys]) if ys else np.zeros(0)
    finite = finite[finite > 0]
    return int(np.floor(np.log10(finite.max()))) if len(finite) else 0


def _set_options(dropdown, options: list[str]) -> None:
    """New options, sent only if they changed (viser keeps the chosen one where it is still
    offered, else moves to the first)."""
    if tuple(options) != tuple(dropdown.options):
        dropdown.options = options


# ----------------------------------------------------------------------------------- panel
class RunsPanel:
    """One tab's Runs folder. `session` is a lab.app.Session (its client, lock, load_checkpoint)."""

    PLOTS = (  # (handle attribute, curve kind, keys, title)
        ("loss_plot", "train", ("loss", "action_loss", "avoid_loss"), "loss (total, action, avoid)"),
        ("lr_plot", "train", ("lr",), "learning rate"),
        ("eval_plot", "eval", ("mnc", "success_rate"), "MNC and SR per checkpoint"),
        # the gate: the same checkpoints prompted with z = 0 and with no avoid token (train.eval_ablations)
        ("gate_plot", "eval", ("mnc", "mnc_z0", "mnc_no_avoid"), "the gate: MNC by prompt (task, z = 0, no box)"),
    )

    def __init__(self, session, watcher: RunsWatcher, expand: bool = False):
        self.session, self.watcher = session, watcher
        self.env = session.env
        self.rows: list[dict] = []
        self._error = ""
        self.checkpoints: dict[str, str] = {}  # label -> path, of the selected run
        self.recording_paths: dict[str, str] = {}  # label -> path
        self.replay_server = None
        self._lock = threading.RLock()
        self._shown: tuple = ()  # (row of A, row of B) drawn last: redraw only when they change
        gui = session.client.gui
        self.folder = gui.add_folder("Runs", expand_by_default=expand)
        with self.folder:
            self.table = gui.add_markdown("")
            # every run under the root is listed; those of other envs apart, as they cannot be prompted here
            self.others_folder = gui.add_folder("Runs of other envs", expand_by_default=False)
            with self.others_folder:
                self.others_table = gui.add_markdown("")
            self.run_choice = gui.add_dropdown("Run", options=[NONE_RUN], hint=f"runs of {self.env} under {watcher.root}")
            self.compare_choice = gui.add_dropdown("Compare with", options=[NO_COMPARE],
                                                   hint="a second run drawn dashed in the same charts")
            self.detail = gui.add_markdown("")
            for attr, kind, keys, title in self.PLOTS:
                setattr(self, attr, gui.add_uplot(
                    data=(np.zeros(0),) * (len(keys) + 1),
                    series=({"label": "step"},) + tuple(_series(k, False, kind) for k in keys),
                    title=title, aspect=2.2, visible=False, legend={"live": False},
                    scales=eval_scales([]) if kind == "eval" else STEP_X, axes=eval_axes(keys) if kind == "eval" else None))
            self.checkpoint_choice = gui.add_dropdown("Checkpoint", options=[PICK_CHECKPOINT],
                                                      hint="prompt this checkpoint in this tab (other tabs keep theirs)")
            self.checkpoint_md = gui.add_markdown("")
            self.recording_choice = gui.add_dropdown("Recording", options=[NO_RECORDINGS])
            self.replay_button = gui.add_button("Open in replay", disabled=True)
            self.replay_md = gui.add_markdown("")
        self.run_choice.on_update(lambda ev: ev.client is not None and self.show_selected())
        self.compare_choice.on_update(lambda ev: ev.client is not None and self.show_selected())
        self.checkpoint_choice.on_update(lambda ev: ev.client is not None and self._choose_checkpoint())
        self.replay_button.on_click(lambda ev: self.open_replay())
        self.update(watcher.rows, initial=True)
        watcher.subscribe(self.update)

    # -- runs list --------------------------------------------------------------------------------
    def _connected(self) -> bool:
        return self.session.client.client_id in self.session.lab.server.get_clients()

    def env_rows(self) -> list[dict]:
        return [r for r in self.rows if r["env"] == self.env]

    def row(self, name: str) -> dict | None:
        return next((r for r in self.env_rows() if r["name"] == name), None)

    def update(self, rows: list[dict], initial: bool = False) -> None:
        """A poll's rows: table, dropdown options, and the charts of a run that moved on."""
        if not initial and not self._connected():
            return  # the tab closed and its session is about to unsubscribe: nobody would see it
        with self._lock:
            if not initial and rows == self.rows and self.watcher.error == self._error:
                self._check_recordings()
                return
            self.rows, self._error = rows, self.watcher.error
            text = runs_table(self.env_rows(), f"{self.env} runs")
            text += "\n\nMNC/SR: the chosen checkpoint's (SR within 0.05 of the best, then the lowest MNC)."
            if self.watcher.error:
                text = f"⚠️ {self.watcher.error}\n\n{text}"
            self.table.content = text
            others = [r for r in rows if r["env"] != self.env]
            self.others_table.content = runs_table(others, "runs of other envs")
            self.others_folder.label = f"Runs of other envs ({len(others)})"
            names = [r["name"] for r in self.env_rows()]
            _set_options(self.run_choice, names or [NONE_RUN])
            if initial and names:
                self.run_choice.value = self._initial_run(names)
            _set_options(self.compare_choice, [NO_COMPARE] + names)
            self.show_selected()

    def _initial_run(self, names: list[str]) -> str:
        """The run the tab's checkpoint comes from, else the newest run."""
        ckpt = self.session.checkpoint_path
        for r in self.env_rows():
            if ckpt is not None and Path(r["path"]).resolve() in Path(ckpt).resolve().parents:
                return r["name"]
        return names[-1]

    # -- the selected runs --------------------------------------------------------------------------
    def show_selected(self) -> None:
        """Draw the selected run (and the compared one) unless they are drawn as they are already."""
        from radt.tracking import recordings, run_labels

        with self._lock:
            a = self.row(self.run_choice.value)
            b = self.row(self.compare_choice.value)
            if b is not None and a is not None and b["name"] == a["name"]:
                b = None
            shown = (a, b)
            if shown == self._shown:
                self._check_recordings()
                return
            self._shown = shown
            if a is None:
                self.detail.content = ""
                for attr, *_ in self.PLOTS:
                    getattr(self, attr).visible = False
                self._set_checkpoints({})
                self._set_recordings([])
                return
            if b is None:
                self.detail.content = run_detail(a)
            else:  # the legend says A and B; what tells them apart is here
                la, lb = run_labels([a["path"], b["path"]])
                self.detail.content = (f"A (solid) `{la}`: {run_detail(a)}\n\nB (dashed) `{lb}`: {run_detail(b)}")
            self._set_checkpoints(checkpoint_entries(a["path"]))
            self._set_recordings(recordings(a["path"]))
            self._draw([a] if b is None else [a, b])  # last: drawn charts mean the whole run is shown

    def _draw(self, rows: list[dict]) -> None:
        """The charts of run A (and run B, dashed). The learning rate is drawn times 10^-e (in the
        title), so that its ticks are readable."""
        from radt.tracking import curves

        data = [curves(r["path"]) for r in rows]
        with self.session.client.atomic():
            for attr, kind, keys, title in self.PLOTS:
                cols = [(c[kind]["step"], [c[kind][k] for k in keys]) for c in data]
                h = getattr(self, attr)
                if attr == "lr_plot":
                    e = power_of_ten([y for _, ys in cols for y in ys])
                    cols = [(x, [y / 10.0 ** e for y in ys]) for x, ys in cols]
                    title = f"{title} (× 1e{e})" if e else title
                series = overlay(cols)
                if kind == "eval":
                    h.scales = {**eval_scales([y for _, ys in cols for k, y in zip(keys, ys) if k.startswith("mnc")]),
                                **step_scale(series[0])}
                else:
                    h.scales = step_scale(series[0])
                h.title = title
                h.series = ({"label": "step"},) + tuple(_series(k, i > 0, kind) for i in range(len(rows)) for k in keys)
                h.data = series
                h.visible = True

    def _set_checkpoints(self, entries: dict[str, str]) -> None:
        """New options; the entry of the file this tab prompts stays selected (its label may have
        gained its MNC/SR since)."""
        self.checkpoints = entries
        self.checkpoint_choice.options = [PICK_CHECKPOINT] + list(entries)
        self._select_current_checkpoint()

    def _select_current_checkpoint(self) -> None:
        current = self.session.checkpoint_path
        label = next((lab for lab, p in self.checkpoints.items()
                      if current is not None and Path(p).resolve() == Path(current).resolve()), PICK_CHECKPOINT)
        self.checkpoint_choice.value = label

    def _choose_checkpoint(self) -> None:
        with self._lock:
            path = self.checkpoints.get(self.checkpoint_choice.value)
            if path is None:
                return  # the placeholder
            ok, message = self.session.load_checkpoint(path)
            self.checkpoint_md.content = message if ok else f"⚠️ {message}"
            if not ok:
                self._select_current_checkpoint()

    # -- recordings -----------------------------------------------------------------------------------
    def _check_recordings(self) -> None:
        """A run's new .rrd/.mcap (`radt-lab eval --record` of a finished run) changes no row."""
        from radt.tracking import recordings

        a = self.row(self.run_choice.value)
        if a is not None:
            paths = recordings(a["path"])
            if paths != list(self.recording_paths.values()):
                self._set_recordings(paths)
    def _set_recordings(self, paths: list[str]) -> None:
        run = self.row(self.run_choice.value)
        base = Path(run["path"]) if run else None
        self.recording_paths = {str(Path(p).relative_to(base)) if base else p: p for p in paths}
        _set_options(self.recording_choice, list(self.recording_paths) or [NO_RECORDINGS])
        self.replay_button.disabled = not self.recording_paths

    def open_replay(self) -> str | None:
        """Serve the chosen recording with lab.replay on a free port (stopping this tab's previous
        replay); its URL goes in the page. Returns the URL, or None with a message."""
        from lab.replay import ReplayError, replay

        with self._lock:
            path = self.recording_paths.get(self.recording_choice.value)
            if path is None:
                self.replay_md.content = "no recording chosen"
                return None
            self.stop_replay()
            self.replay_md.content = f"opening `{Path(path).name}` ..."
            try:
                self.replay_server = replay(path, host=self.session.lab.host, port=0)
            except (ReplayError, OSError) as e:
                self.replay_md.content = f"⚠️ cannot replay: {e}"
                return None
            url = self.replay_server.url
            self.replay_md.content = f"replaying `{Path(path).name}` at [{url}]({url}) (opens in a new tab)"
            return url

    def stop_replay(self) -> None:
        if self.replay_server is not None:
            self.replay_server.stop()
            self.replay_server = None

    def close(self) -> None:
        self.watcher.unsubscribe(self.update)
        with self._lock:
            self.stop_replay()
