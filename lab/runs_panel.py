"""The lab's Runs panel: the runs under the recordings root, their curves, their checkpoints, their
recordings, in every tab.

One `RunsWatcher` per server polls `radt.runs.list_runs(root)` in a background thread (cheap: it
reads only status.json, chosen.json and the tail of metrics.jsonl) and tells each tab's `RunsPanel`
when a row changed, so a run that is training moves forward on the page by itself.

A tab's panel lists this env's runs, narrowed by a filter (a `radt-lab runs --where` expression, tags
included: `tags=baseline`), and draws every run ticked under "Overlay" (and the selected one) in the
same uPlot charts, one colour per run with its name in the legend: action and avoid losses (EMA
smoothing as TensorBoard's, a log axis), the learning rate, MNC and SR per checkpoint, the gate (the
same checkpoints prompted with the task, z = 0 and no box, together), and the system figures each
train line logs (CPU, memory, GPU memory under CUDA). Every axis is labelled with its unit; hovering
shows each run's value at that step; dragging across a chart zooms it (double-click: back). The
selected run's tags and note are edited here (tags.json, as `radt-lab runs tag/note`). Choosing one of
its checkpoints makes it the policy of that tab only (`Session.load_checkpoint`); only regular files
inside the recordings root are offered or loaded (a symlink out is neither); a file that does not load
is a message and the tab keeps its policy. Only runs of the lab's env are offered: a maze checkpoint
cannot answer a fetch prompt. Two run folders with one run name are both listed, told apart by their
folder. The run's .rrd/.mcap recordings open in `lab.replay` on a free port; a tab has at most one
replay server.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Callable

import numpy as np

from lab.log import log

NONE_RUN = "(no runs of this env yet)"
PICK_CHECKPOINT = "(pick a checkpoint to prompt it)"
NO_RECORDINGS = "(no recordings in this run)"
STATE_MARK = {
    "running": "▶ running",
    "finished": "✔ finished",
    "crashed": "✖ crashed",
    "interrupted": "⏸ interrupted",
    "new": "new",
}
# one colour per drawn run (matplotlib's tab10), in the order they are drawn; the selected run first
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
# within one run's colour, a chart's second and third series are dashed and dotted (the gate's z = 0 and
# no box, the GPU's memory)
DASHES = (None, (6.0, 4.0), (2.0, 3.0))
MAX_TEXT = 1000  # a filter, tags or note longer than this is cut before parsing (a pasted 20 MB is not parsed)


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
        from radt.runs import list_runs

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


def _cell(v, fmt: str = ".3f", scale: float = 1.0) -> str:
    return "–" if v is None else format(v * scale, fmt)


def _mnc_scale(env: str | None) -> float:
    from radt.cli.runs import MNC_SCALE

    return MNC_SCALE.get(env, 1)


def labels(rows: list[dict]) -> dict[str, str]:
    """{run path: the name the panel shows}: the run's name, and where two folders carry one name
    (a copied run), the folder too, so that both are listed and either can be picked."""
    count: dict[str, int] = {}
    for r in rows:
        count[r["name"]] = count.get(r["name"], 0) + 1
    out = {}
    for r in rows:
        path = Path(r["path"])
        where = f"{path.parent.name}/{path.name}" if r.get("sweep") else path.name
        out[r["path"]] = r["name"] if count[r["name"]] == 1 else f"{r['name']} [{where}]"
    return out


def runs_table(rows: list[dict], what: str = "runs") -> str:
    """Runs as a markdown table: state, progress, and the chosen checkpoint's MNC (its unit in the
    header) and SR. A sweep's trials come after the other runs, as a group under the sweep's name,
    ranked as `radt-lab runs compare SWEEP` ranks them (the selection rule applied again and again)."""
    from radt.cli.runs import mnc_column
    from radt.runs import rank_by_selection

    if not rows:
        return f"no {what} yet"
    header, per_row = mnc_column(rows)
    names = labels(rows)

    def line(r: dict, rank: str = "") -> str:
        from radt.cli.runs import mnc_unit

        name = names[r["path"]] if r["env"] else f"{names[r['path']]} (env unknown)"
        step = f"{r['step'] or 0}/{r['total_steps']}" if r["total_steps"] else str(r["step"] or 0)
        mnc = _cell(r["mnc"], scale=_mnc_scale(r["env"]))
        if per_row and r["mnc"] is not None and mnc_unit(r["env"]):
            mnc += f" ({mnc_unit(r['env'])})"
        tags = ", ".join(r.get("tags") or [])
        return (
            f"| {rank}{name}{f' `{tags}`' if tags else ''} | {STATE_MARK.get(r['state'], r['state'])} | {step} | "
            f"{mnc} | {_pct(r['success_rate'])} |"
        )

    lines = [f"| run | state | step | {header} | SR |", "|---|---|---|---|---|"]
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
    from radt.cli.runs import mnc_header

    parts = [
        f"**{row['name']}** · {row['preset'] or row['env']} · seed {row['seed']} · "
        f"{STATE_MARK.get(row['state'], row['state'])} at step {row['step'] or 0}"
        + (f" of {row['total_steps']}" if row["total_steps"] else "")
    ]
    if row["wall_time"] is not None:
        parts[0] += f" · {row['wall_time'] / 60:.1f} min"
    if row["chosen_step"] is not None:
        parts.append(
            f"chosen: step {row['chosen_step']} ({mnc_header(row['env'])} "
            f"{_cell(row['mnc'], scale=_mnc_scale(row['env']))}, SR {_pct(row['success_rate'])}; "
            "its training-time evaluation, one seed)"
        )
    if row.get("note"):
        parts.append(f"note: {row['note']}")
    if row.get("error"):
        parts.append(f"⚠️ {row['error']}")
    return "\n\n".join(parts)


def checkpoint_entries(run) -> dict[str, str]:
    """{dropdown label: path} of a run's checkpoints, oldest first, then model.pt (the chosen one's
    copy); regular files inside the run only (runs.own_file)."""
    from radt import runs

    out = {}
    for c in runs.checkpoints(run):
        label = f"step {c['step']} · MNC {_cell(c['mnc'])} · SR {_pct(c['success_rate'])}"
        out[label + (" ★" if c["chosen"] else "")] = c["path"]
    model = runs.RunDir(run).model
    if runs.own_file(model, Path(run)):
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


SHORT = {
    "loss": "loss",
    "action_loss": "action",
    "avoid_loss": "avoid",
    "lr": "lr",
    "mnc": "task",
    "success_rate": "SR",
    "mnc_z0": "z=0",
    "mnc_no_avoid": "no box",
    "cpu_percent": "CPU",
    "rss_mb": "RAM",
    "gpu_mem_mb": "GPU",
}
# uPlot's x defaults to time (seconds since 1970); ours is the training step
STEP_X = {"x": {"time": False}}


def step_scale(x: np.ndarray) -> dict:
    """The x scale: the training step; with a single step a range around it, since uPlot draws nothing
    on a zero-width x range (a run's first checkpoint was an empty chart)."""
    x = np.asarray(x, np.float64)
    if len(x) and np.nanmin(x) == np.nanmax(x):
        pad = max(abs(float(x[0])) * 0.1, 1.0)
        return {"x": {"time": False, "auto": False, "range": (float(x[0]) - pad, float(x[0]) + pad)}}
    return STEP_X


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


class Chart:
    """One chart of the panel: which curves it draws and how its y axis reads.
    kind: "train" | "eval" (runs.curves); keys: the curves, drawn per run in its colour (the
    first solid, then dashed, dotted); y: the axis label; log: the "log y" control applies; smooth:
    the smoothing applies (raw drawn faint beneath); mnc: values in the env's MNC unit; unit01: SR."""

    def __init__(self, attr, kind, keys, title, y, log=False, smooth=False, mnc=False, unit01=False):
        self.attr, self.kind, self.keys, self.title, self.y = attr, kind, keys, title, y
        self.log, self.smooth, self.mnc, self.unit01 = log, smooth, mnc, unit01


CHARTS = (
    Chart("loss_plot", "train", ("action_loss",), "action loss", "loss", log=True, smooth=True),
    Chart("avoid_plot", "train", ("avoid_loss",), "avoid-awareness loss (BCE)", "loss", log=True, smooth=True),
    Chart("lr_plot", "train", ("lr",), "learning rate", "lr"),
    Chart("eval_plot", "eval", ("mnc",), "MNC per checkpoint (task prompt)", "MNC", mnc=True),
    Chart("sr_plot", "eval", ("success_rate",), "SR per checkpoint (task prompt)", "SR", unit01=True),
    # the gate: the same checkpoints prompted with z = 0 and with no avoid token (train.eval_ablations)
    Chart(
        "gate_plot",
        "eval",
        ("mnc", "mnc_z0", "mnc_no_avoid"),
        "the gate: MNC by prompt (solid task, dashed z = 0, dotted no box)",
        "MNC",
        mnc=True,
    ),
    Chart("system_plot", "train", ("cpu_percent",), "CPU of the training process (100 = one core)", "CPU %"),
    Chart("memory_plot", "train", ("rss_mb", "gpu_mem_mb"), "memory (solid: resident, dashed: GPU)", "MB"),
)


def chart_options(
    chart: Chart, names: list[str], x: np.ndarray, ys: list[np.ndarray], log: bool, unit: str, smoothing: float
) -> dict:
    """uPlot's series, scales and axes for `chart` over the drawn runs (`names`, in colour order)."""
    series = [{"label": "step"}]
    for i, name in enumerate(names):
        colour = PALETTE[i % len(PALETTE)]
        for j, k in enumerate(chart.keys):
            label = name if len(chart.keys) == 1 else f"{name} {SHORT[k]}"
            if chart.smooth and smoothing > 0:  # the raw curve faint beneath its smoothed one
                series.append({"label": f"{label} (raw)", "stroke": colour + "40", "width": 1})
            s = {"label": label, "stroke": colour, "width": 1.5, "points": {"show": chart.kind == "eval", "size": 5}}
            if DASHES[j] is not None:
                s["dash"] = DASHES[j]
            series.append(s)
    y_scale: dict = {"auto": True}
    if log and chart.log:
        y_scale = {"distr": 3, "log": 10}
    elif chart.unit01:
        y_scale = {"auto": False, "range": (0.0, 1.0)}
    elif chart.mnc:  # a cost is never negative: zero at the bottom, visible when every run is at 0
        top = max((float(np.nanmax(y)) for y in ys if np.isfinite(y).any()), default=0.0)
        y_scale = {"auto": False, "range": (0.0, max(1.15 * top, 0.05))}
    ylabel = chart.y + (f" ({unit})" if unit else "") + (", log" if log and chart.log else "")
    axes = ({"label": "training step"}, {"label": ylabel})
    return {"series": tuple(series), "scales": {**step_scale(x), "y": y_scale}, "axes": axes}


# ----------------------------------------------------------------------------------- panel
class RunsPanel:
    """One tab's Runs folder. `session` is a lab.app.Session (its client, lock, load_checkpoint)."""

    PLOTS = CHARTS

    def __init__(self, session, watcher: RunsWatcher, expand: bool = False):
        self.session, self.watcher = session, watcher
        self.env = session.env
        self.rows: list[dict] = []
        self._error = ""
        self.names: dict[str, str] = {}  # path -> shown name, of this env's runs
        self.checkpoints: dict[str, str] = {}  # label -> path, of the selected run
        self.recording_paths: dict[str, str] = {}  # label -> path
        self.overlay_boxes: dict[str, object] = {}  # run path -> its checkbox
        self.replay_server = None
        self._lock = threading.RLock()
        self._shown: tuple = ()  # what was drawn last: redraw only when it changes
        gui = session.client.gui
        self.gui = gui
        self.folder = gui.add_folder("Runs", expand_by_default=expand)
        with self.folder:
            self.where = gui.add_text(
                "Filter",
                initial_value="",
                hint="a `radt-lab runs --where` expression, e.g. tags=baseline or model.n_layer>=2 and mnc<0.05",
            )
            self.filter_md = gui.add_markdown("")
            self.table = gui.add_markdown("")
            # every run under the root is listed; those of other envs apart, as they cannot be prompted here
            self.others_folder = gui.add_folder("Runs of other envs", expand_by_default=False)
            with self.others_folder:
                self.others_table = gui.add_markdown("")
            self.run_choice = gui.add_dropdown(
                "Run", options=[NONE_RUN], hint=f"runs of {self.env} under {watcher.root}"
            )
            self.overlay_folder = gui.add_folder("Overlay", expand_by_default=True)
            with self.overlay_folder:
                self.overlay_md = gui.add_markdown("the selected run is drawn; tick others to overlay them")
            self.smoothing = gui.add_slider(
                "Smoothing",
                min=0.0,
                max=0.99,
                step=0.01,
                initial_value=0.6,
                hint="the losses' exponential moving average, as TensorBoard's (0: raw)",
            )
            self.log_y = gui.add_checkbox("Log y (losses)", initial_value=False)
            self.detail = gui.add_markdown("")
            for c in CHARTS:
                setattr(
                    self,
                    c.attr,
                    gui.add_uplot(
                        data=(np.zeros(0), np.zeros(0)),
                        series=({"label": "step"}, {"label": c.y}),
                        title=c.title,
                        aspect=1.6,
                        visible=False,
                        legend={"live": True},
                        padding=(14, 18, 0, 0),
                        cursor={"drag": {"x": True, "y": False, "setScale": True}},
                        scales=STEP_X,
                    ),
                )
            with gui.add_folder("Tags and note", expand_by_default=False):
                self.tags_text = gui.add_text("Tags", initial_value="", hint="comma-separated, e.g. baseline, paper")
                self.note_text = gui.add_text("Note", initial_value="")
                self.marks_button = gui.add_button("Save tags and note")
                self.marks_md = gui.add_markdown("")
            self.checkpoint_choice = gui.add_dropdown(
                "Checkpoint",
                options=[PICK_CHECKPOINT],
                hint="prompt this checkpoint in this tab (other tabs keep theirs)",
            )
            self.checkpoint_md = gui.add_markdown("")
            self.recording_choice = gui.add_dropdown("Recording", options=[NO_RECORDINGS])
            self.replay_button = gui.add_button("Open in replay", disabled=True)
            self.replay_md = gui.add_markdown("")
        self.run_choice.on_update(lambda ev: ev.client is not None and self._select())
        self.where.on_update(lambda ev: ev.client is not None and self.update(self.rows, force=True))
        self.smoothing.on_update(lambda ev: ev.client is not None and self.show_selected())
        self.log_y.on_update(lambda ev: ev.client is not None and self.show_selected())
        self.marks_button.on_click(lambda ev: self.save_marks())
        self.checkpoint_choice.on_update(lambda ev: ev.client is not None and self._choose_checkpoint())
        self.replay_button.on_click(lambda ev: self.open_replay())
        self.update(watcher.rows, initial=True)
        watcher.subscribe(self.update)

    # -- runs list --------------------------------------------------------------------------------
    def _connected(self) -> bool:
        return self.session.client.client_id in self.session.lab.server.get_clients()

    def env_rows(self) -> list[dict]:
        """This env's runs that pass the filter (all of them when the filter is empty or does not parse)."""
        from radt.runs import RunError, where

        rows = [r for r in self.rows if r["env"] == self.env]
        expr = str(self.where.value)[:MAX_TEXT].strip()
        if not expr:
            self.filter_md.content = ""
            return rows
        try:
            kept = where(rows, expr)
        except RunError as e:
            self.filter_md.content = f"⚠️ {str(e)[:300]}; showing every run"
            return rows
        self.filter_md.content = f"{len(kept)} of {len(rows)} {self.env} runs match"
        return kept

    def row(self, name: str) -> dict | None:
        """The shown run of that (shown) name."""
        path = next((p for p, n in self.names.items() if n == name), None)
        return next((r for r in self.rows if r["path"] == path), None) if path else None

    def update(self, rows: list[dict], initial: bool = False, force: bool = False) -> None:
        """A poll's rows (or a new filter): table, dropdown options, overlay boxes, and the charts of a
        run that moved on."""
        if not initial and not force and not self._connected():
            return  # the tab closed and its session is about to unsubscribe: nobody would see it
        with self._lock:
            if not initial and not force and rows == self.rows and self.watcher.error == self._error:
                self._check_recordings()
                return
            self.rows, self._error = rows, self.watcher.error
            shown = self.env_rows()
            self.names = labels([r for r in rows if r["env"] == self.env])
            text = runs_table(shown, f"{self.env} runs")
            text += (
                "\n\nMNC/SR: the chosen checkpoint's (SR within 0.05 of the best, then the lowest MNC), "
                "its training-time evaluation over one seed."
            )
            if self.watcher.error:
                text = f"⚠️ {self.watcher.error}\n\n{text}"
            self.table.content = text
            others = [r for r in rows if r["env"] != self.env]
            self.others_table.content = runs_table(others, "runs of other envs")
            self.others_folder.label = f"Runs of other envs ({len(others)})"
            names = [self.names[r["path"]] for r in shown]
            _set_options(self.run_choice, names or [NONE_RUN])
            if initial and names:
                self.run_choice.value = self._initial_run(shown)
            self._set_overlay_boxes(shown)
            self.show_selected()

    def _initial_run(self, shown: list[dict]) -> str:
        """The run the tab's checkpoint comes from, else the newest run."""
        ckpt = self.session.checkpoint_path
        for r in shown:
            if ckpt is not None and Path(r["path"]).resolve() in Path(ckpt).resolve().parents:
                return self.names[r["path"]]
        return self.names[shown[-1]["path"]]

    def _set_overlay_boxes(self, shown: list[dict]) -> None:
        """One checkbox per shown run (kept ticked across polls); rebuilt only when the runs change."""
        paths = [r["path"] for r in shown]
        if paths == list(self.overlay_boxes) and all(self.overlay_boxes[p].label == self.names[p] for p in paths):
            return
        ticked = {p for p, box in self.overlay_boxes.items() if box.value}
        for box in self.overlay_boxes.values():
            box.remove()
        self.overlay_boxes = {}
        with self.overlay_folder:
            for p in paths:
                box = self.gui.add_checkbox(self.names[p], initial_value=p in ticked)
                box.on_update(lambda ev: ev.client is not None and self.show_selected())
                self.overlay_boxes[p] = box
        self.overlay_folder.label = f"Overlay ({len(paths)} runs)"

    def overlay_runs(self, names: list[str]) -> None:
        """Tick exactly these runs (by shown name) for the overlay, as a person ticking boxes would."""
        with self._lock:
            wanted = set(names)
            unknown = wanted - {self.names[p] for p in self.overlay_boxes}
            if unknown:
                raise ValueError(f"overlay: no shown run named {', '.join(sorted(unknown))}")
            for p, box in self.overlay_boxes.items():
                box.value = self.names[p] in wanted
            self.show_selected()

    def drawn(self) -> list[dict]:
        """The runs the charts draw, in colour order: the selected one, then every ticked one."""
        a = self.row(self.run_choice.value)
        out = [a] if a is not None else []
        for p, box in self.overlay_boxes.items():
            r = next((r for r in self.rows if r["path"] == p), None)
            if box.value and r is not None and (a is None or r["path"] != a["path"]):
                out.append(r)
        return out

    # -- the selected runs --------------------------------------------------------------------------
    def _select(self) -> None:
        a = self.row(self.run_choice.value)
        if a is not None:
            self.tags_text.value = ", ".join(a.get("tags") or [])
            self.note_text.value = a.get("note") or ""
            self.marks_md.content = ""
        self.show_selected()

    def show_selected(self) -> None:
        """Draw the selected run and the overlaid ones unless they are drawn as they are already."""
        from radt.runs import recordings, run_labels

        with self._lock:
            rows = self.drawn()
            shown = (
                tuple(map(lambda r: tuple(sorted((k, str(v)) for k, v in r.items())), rows)),
                float(self.smoothing.value),
                bool(self.log_y.value),
            )
            if shown == self._shown:
                self._check_recordings()
                return
            self._shown = shown
            if not rows:
                self.detail.content = ""
                for c in CHARTS:
                    getattr(self, c.attr).visible = False
                self._set_checkpoints({})
                self._set_recordings([])
                return
            a = rows[0]
            if len(rows) == 1:
                self.detail.content = run_detail(a)
                if not self.tags_text.value and a.get("tags"):
                    self.tags_text.value = ", ".join(a["tags"])
            else:  # the legend names the runs; what tells them apart is here
                diff = run_labels([r["path"] for r in rows])
                self.detail.content = (
                    run_detail(a)
                    + "\n\n"
                    + "\n".join(
                        f"- <span style='color:{PALETTE[i % len(PALETTE)]}'>■</span> {self.names.get(r['path'], r['name'])}"
                        + (f": `{d}`" if d != r["name"] else "")
                        for i, (r, d) in enumerate(zip(rows, diff))
                    )
                )
            self._set_checkpoints(checkpoint_entries(a["path"]))
            self._set_recordings(recordings(a["path"]))
            self._draw(rows)  # last: drawn charts mean the whole run is shown

    def _draw(self, rows: list[dict]) -> None:
        """Every chart over the drawn runs. The learning rate is drawn times 10^-e (in the axis label),
        so that its ticks are readable; MNC in the env's unit (the maze's 1e-2)."""
        from radt.cli.runs import mnc_unit
        from radt.runs import curves, smooth_ema

        data = [curves(r["path"]) for r in rows]
        names = [self.names.get(r["path"], r["name"]) for r in rows]
        smoothing, log_y = float(self.smoothing.value), bool(self.log_y.value)
        scale = _mnc_scale(self.env)
        with self.session.client.atomic():
            for c in CHARTS:
                cols = []
                for d in data:
                    ys = [d[c.kind][k] * (scale if c.mnc else 1) for k in c.keys]
                    if c.smooth and smoothing > 0:
                        ys = [v for y in ys for v in (y, smooth_ema(y, smoothing))]
                    cols.append((d[c.kind]["step"], ys))
                h = getattr(self, c.attr)
                ys_all = [y for _, ys in cols for y in ys]
                if not any(np.isfinite(y).any() for y in ys_all):
                    h.visible = False  # nothing logged for it (no ablations, no GPU, an older run)
                    continue
                unit = mnc_unit(self.env) if c.mnc else ""
                if c.attr == "lr_plot":
                    e = power_of_ten(ys_all)
                    cols = [(x, [y / 10.0**e for y in ys]) for x, ys in cols]
                    unit = f"× 1e{e}" if e else ""
                series = overlay(cols)
                opts = chart_options(c, names, series[0], [y for _, ys in cols for y in ys], log_y, unit, smoothing)
                h.scales, h.axes, h.series = opts["scales"], opts["axes"], opts["series"]
                h.data = series
                h.visible = True

    # -- tags and note ------------------------------------------------------------------------------
    def save_marks(self) -> bool:
        """The Tags and Note fields into the selected run's tags.json (runs.tag / note); a bad tag
        is a message and nothing is written."""
        from radt import runs

        with self._lock:
            a = self.row(self.run_choice.value)
            if a is None:
                self.marks_md.content = "no run selected"
                return False
            raw = str(self.tags_text.value)[:MAX_TEXT]
            wanted = [t for t in (x.strip() for x in raw.replace(";", ",").split(",")) if t]
            bad = [t for t in wanted if not runs.TAG_PATTERN.fullmatch(t)]
            if bad:
                self.marks_md.content = (
                    f"⚠️ tag {bad[0][:80]!r}: expected 1-64 letters, digits or _ . : + - "
                    "(starting with a letter or digit); nothing saved"
                )
                return False
            try:
                run = Path(a["path"])
                # the folder's tags as they are now: the listing's row may predate the last save
                have = list(runs.summary(run).get("tags") or [])
                for t in have:
                    if t not in wanted:
                        runs.tag(run, t, remove=True)
                for t in wanted:
                    if t not in have:
                        runs.tag(run, t)
                runs.note(run, str(self.note_text.value)[:MAX_TEXT])
            except runs.RunError as e:
                self.marks_md.content = f"⚠️ {str(e)[:300]}"
                return False
            self.marks_md.content = f"saved in `{run.name}/{runs.RunDir.TAGS}`"
        self.watcher.refresh()  # the table and the filter see the new tags now, not at the next poll
        return True

    # -- checkpoints ----------------------------------------------------------------------------------
    def _set_checkpoints(self, entries: dict[str, str]) -> None:
        """New options; the entry of the file this tab prompts stays selected (its label may have
        gained its MNC/SR since)."""
        self.checkpoints = entries
        _set_options(self.checkpoint_choice, [PICK_CHECKPOINT] + list(entries))
        self._select_current_checkpoint()

    def _select_current_checkpoint(self) -> None:
        current = self.session.checkpoint_path
        label = next(
            (
                lab
                for lab, p in self.checkpoints.items()
                if current is not None and Path(p).resolve() == Path(current).resolve()
            ),
            PICK_CHECKPOINT,
        )
        self.checkpoint_choice.value = label

    def _choose_checkpoint(self) -> None:
        from radt.runs import own_file

        with self._lock:
            path = self.checkpoints.get(self.checkpoint_choice.value)
            if path is None:
                return  # the placeholder
            # checked again as it is loaded: the file may have been swapped for a link since it was listed
            if not own_file(Path(path), self.watcher.root):
                self.checkpoint_md.content = (
                    f"⚠️ `{path}` is no longer a regular file inside `{self.watcher.root}`; not loaded"
                )
                self._select_current_checkpoint()
                return
            ok, message = self.session.load_checkpoint(path)
            self.checkpoint_md.content = message if ok else f"⚠️ {message}"
            if not ok:
                self._select_current_checkpoint()

    # -- recordings -----------------------------------------------------------------------------------
    def _check_recordings(self) -> None:
        """A run's new .rrd/.mcap (`radt-lab eval --record` of a finished run) changes no row."""
        from radt.runs import recordings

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
        from radt.runs import own_file

        with self._lock:
            path = self.recording_paths.get(self.recording_choice.value)
            if path is None:
                self.replay_md.content = "no recording chosen"
                return None
            if not own_file(Path(path), self.watcher.root):
                self.replay_md.content = f"⚠️ `{path}` is no longer a regular file inside `{self.watcher.root}`"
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
