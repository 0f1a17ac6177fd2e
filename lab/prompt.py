"""A lab tab's prompt as the user edits it, and the checks of what is typed for its rollouts.

`PromptEditor` holds the tab's current `Task` (goal, start, avoid boxes) and makes the edited
candidates from it; a candidate becomes the prompt only through `take`, which checks it
(lab.scenes.check_task) and leaves the prompt as it was when the check refuses. Every box keeps a
name while others come and go: its gizmo and its GUI folder are found by that name, so a box removed
mid-drag is never confused with the one that took its index. `check_inputs` reads the seed, rollout
count, adelta and z-guidance fields. No viser here: the tab (lab/app.py) draws what this accepts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lab.scenes import PromptError, Task, check_task
from radt.envs import ReachAvoidSpec

MAX_ROLLOUTS = 8  # stochastic-start rollouts one prompt may ask for at once
# The most characters a typed point may have: a cardio state is 15, a fetch point with generous
# decimals under 100. Longer text is refused before it is parsed, logged or shown back, so that a
# 20 MB paste costs what a short one does.
MAX_TEXT = 200
ADELTA_RANGE = (0.0, 5.0)  # the attention boost the tab offers
# z-guidance (model.z_guidance, ours): x + w (x - x with z flipped); past 4 maze's SR falls fast
Z_GUIDANCE_RANGE = (0.0, 4.0)
# action gain (model.action_gain, ours): continuous actions scaled and clipped; 1 is the paper's decoding
ACTION_GAIN_RANGE = (0.25, 8.0)


class PromptEditor:
    """The tab's prompt (`task`) and the edits of it. The `with_*` methods return a candidate Task
    (the prompt itself unchanged) or None where the box they name is gone."""

    def __init__(self, spec: ReachAvoidSpec, task: Task):
        self.spec, self.task = spec, task
        self._next_box = task.n_boxes  # boxes are named b0, b1, ...: an edit renames none of the others

    def take(self, task: Task) -> list[str]:
        """Make `task` the prompt; returns its warnings. Raises PromptError (the prompt kept) when refused."""
        warnings = check_task(self.spec, task)
        self.task = task
        return warnings

    def with_boxes(self, centers, sizes, names=None) -> Task:
        """Every box replaced; new names unless `names` are given."""
        t = self.task.copy()
        t.centers, t.sizes = np.asarray(centers, np.float64), np.asarray(sizes, np.float64)
        if names is None:
            names = [f"b{self._next_box + i}" for i in range(len(t.centers))]
            self._next_box += len(t.centers)
        t.names = list(names)
        return t

    def with_goal(self, goal) -> Task:
        t = self.task.copy()
        t.goal = np.asarray(goal, np.float64)
        return t

    def with_start(self, start) -> Task:
        t = self.task.copy()
        t.start = start
        return t

    def with_box(self, name: str, centre=None, size=None) -> Task | None:
        """Box `name` moved to `centre` and/or resized to `size`."""
        if name not in self.task.names:
            return None
        i = self.task.names.index(name)
        t = self.task.copy()
        if centre is not None:
            t.centers[i] = centre
        if size is not None:
            t.sizes[i] = size
        return t

    def without_box(self, name: str) -> Task | None:
        if name not in self.task.names:
            return None
        i = self.task.names.index(name)
        keep = [j for j in range(self.task.n_boxes) if j != i]
        return self.with_boxes(self.task.centers[keep], self.task.sizes[keep], [self.task.names[j] for j in keep])

    def with_new_box(self, centre, size) -> Task:
        self._next_box += 1
        return self.with_boxes(
            np.vstack([self.task.centers, centre]),
            np.vstack([self.task.sizes, size]),
            self.task.names + [f"b{self._next_box}"],
        )

    def dragged(self, what: str, index: int, x: np.ndarray) -> Task | None:
        """A gizmo dragged to native point `x`: the goal, or box `index` (None if that box is gone)."""
        t = self.task.copy()
        if what == "goal":
            t.goal = x
        elif index < self.task.n_boxes:
            t.centers[index] = x
        else:
            return None
        return t

    def for_rollout(self, z: int, random_start: bool) -> Task:
        """The prompt as a job runs it: its z token, and no start where each rollout draws its own."""
        t = self.task.copy()
        t.z = z
        if random_start:
            t.start = None
        return t


def bounded_text(text, what: str, limit: int = MAX_TEXT) -> str:
    """`text` as a str when it is at most `limit` characters, else PromptError naming the field and
    the length (only the text's first characters are quoted)."""
    text = text if isinstance(text, str) else str(text)
    if len(text) > limit:
        raise PromptError(
            f"{what}: {len(text):,} characters typed ({text[:24]!r}...), expected at most {limit}; "
            "the previous value stays"
        )
    return text


@dataclass
class RolloutInputs:
    """The rollout fields as a job can take them. `notes`, by field ("seed", "n", "adelta",
    "z_guidance", "action_gain"): why that field's value was replaced; the tab shows the replacement in
    the field and the note on the page."""

    seed: int
    n: int
    adelta: float
    notes: dict[str, str]
    z_guidance: float = 0.0
    action_gain: float = 1.0


def check_inputs(
    seed,
    n,
    adelta,
    trained_adelta: float,
    z_guidance=0.0,
    trained_z_guidance: float = 0.0,
    action_gain=1.0,
    trained_action_gain: float = 1.0,
) -> RolloutInputs:
    """Seed, rollout count, adelta, z-guidance and action gain as typed, clamped or refused: a value the
    rollout cannot take is replaced here, where it was typed, instead of failing on the scheduler's
    thread. A refused adelta, z-guidance or gain falls back to the policy's own (`trained_*`)."""
    notes = {}
    typed_seed = seed
    try:
        seed = int(typed_seed)
    except (TypeError, ValueError, OverflowError):
        seed = -1
    if not 0 <= seed < 2**31:
        notes["seed"] = f"Seed {typed_seed!r}: expected an integer in [0, 2^31); set to 0"
        seed = 0
    typed_n = n
    n = int(typed_n) if np.isfinite(typed_n) else 1
    if not 1 <= n <= MAX_ROLLOUTS:
        notes["n"] = f"Rollouts {typed_n!r}: expected 1..{MAX_ROLLOUTS}; clamped"
        n = int(np.clip(n, 1, MAX_ROLLOUTS))
    a = _in_range(adelta, ADELTA_RANGE, trained_adelta, "adelta", "adelta", notes)
    w = _in_range(z_guidance, Z_GUIDANCE_RANGE, trained_z_guidance, "z_guidance", "z-guidance", notes)
    g = _in_range(action_gain, ACTION_GAIN_RANGE, trained_action_gain, "action_gain", "action gain", notes, 1.0)
    return RolloutInputs(seed, n, a, notes, w, g)


def _in_range(
    value, bounds: tuple[float, float], fallback: float, field: str, label: str, notes: dict, neutral: float = 0.0
) -> float:
    """`value` as a float within `bounds`; else `fallback` (`neutral`, the paper's value, when that is
    out of bounds too), noted."""
    lo, hi = bounds
    try:
        x = float(value)
    except (TypeError, ValueError):
        x = float("nan")
    if np.isfinite(x) and lo <= x <= hi:
        return x
    keep = float(fallback) if np.isfinite(fallback) and lo <= float(fallback) <= hi else neutral
    notes[field] = f"{label} {value!r}: expected a number in [{lo:g}, {hi:g}]; kept {keep:g}"
    return keep
