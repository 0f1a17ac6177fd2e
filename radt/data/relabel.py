"""Hindsight goal and avoid-box relabeling (paper 3.2, appendix A.2 Algorithms 1 and 2).

Random-policy trajectories carry no reward and no cost; every training prompt is made in hindsight:
- goal: the trajectory's last state s_l (MGPO's option: l a random prefix length in
  [min_prefix, length], the trajectory cut there);
- avoid boxes and z: pass one (Alg. 1) draws n in [n_avoid_min, n_avoid_max] boxes of width
  U[0, w_max] around sampled centroids and sets z = 1 iff no state s_0..s_l (the goal state
  included) lies inside any box; pass two (Alg. 2) copies the dataset and re-samples the boxes
  until z flips, so each trajectory appears once with z = 1 and once with z = 0 and the pair differs
  only in the prompt (the paired dataset).
- per-step labels k_t = 1 iff s_t lies outside every box (t < l), for the avoid-awareness loss.

Two options are not the paper's: `goal_outside_boxes` rejects boxes that contain the goal s_l (with
short prefixes about half the z = 0 prompts would ask to reach a goal inside the region to avoid),
and `z_one_only` (an ablation) trains on the z = 1 prompts alone.

Pass two is bounded: after `max_retries` re-samples a row gets a box that gives the wanted z
directly (z = 0: a box around one of its states; z = 1: boxes placed at the free candidate points
farthest from every state, shrunk below that distance) and is counted in `fallbacks`. Everything is
vectorised over trajectories (re-sampling only the rows not yet flipped); only the contour sampler's
hulls loop over trajectories, once each.

Boxes per prompt vary in number; prompts are padded to N = n_avoid_max with `box_mask`. A padding
slot repeats the prompt's first box, so code that forgets the mask still computes the same z and k.

    prompts = relabel_paired(dataset, spec, cfg.relabel, seed=0)
    batches = BatchSampler(dataset, spec, cfg.relabel, seed=0)     # mode paired | per_batch
    batch = batches.sample(128)   # states, actions, timesteps, traj_mask, goal, boxes, box_mask, z, k
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from radt import boxes as boxlib
from radt.config import RelabelConfig
from radt.data.samplers import Prepared, make_sampler
from radt.envs import ReachAvoidSpec
from radt.data.on_path import box_free, relabel_on_path
from radt.data.on_path_discrete import box_one_step_ahead, state_graph
from radt.data.prompts import (
    _BLOCK,
    Prompts,
    RelabelError,
    _check_data,
    avoid_labels,
    avoid_success,
    box_ahead,
    check_config,
    concat_prompts,
    goal_inside,
    prefix_lengths,
)

# z = 1 fallback: candidate points tried per row (half from the sampler, half uniform in the bounds)
_CANDIDATES = 32
# a free candidate must be at least this far (L-infinity, box dims) from every state: float32 box faces
_MIN_CLEARANCE = 1e-5


# -- labels ------------------------------------------------------------------------------------------


# -- drawing boxes -----------------------------------------------------------------------------------


def _pad(boxes: np.ndarray, n: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """(R, n_max, 2d) boxes with n real per row -> (R, N, 2d), mask; padding repeats box 0."""
    R, n_max, _ = boxes.shape
    mask = np.arange(N)[None, :] < n[:, None]
    src = np.where(mask, np.arange(N)[None, :], 0)
    src = np.minimum(src, n_max - 1)
    return np.take_along_axis(boxes, src[..., None], axis=1), mask


def _widths(sampler, shape, cfg: RelabelConfig, rng) -> np.ndarray:
    if sampler.fixed_width is not None:
        return np.full(shape, sampler.fixed_width, np.float32)
    return rng.uniform(0.0, cfg.w_max, size=shape).astype(np.float32)


def _draw_boxes(sampler, prepared: Prepared, rows, spec, cfg, rng, return_info: bool = False):
    """One Alg. 1 draw for `rows` of `prepared`: n boxes each, padded to n_avoid_max."""
    R = len(rows)
    n = rng.integers(cfg.n_avoid_min, cfg.n_avoid_max + 1, size=R)
    c, info = sampler.draw(prepared, rows, n, rng)
    w = _widths(sampler, c.shape[:2], cfg, rng)
    boxes = boxlib.from_centroid(c, w, spec.state_low, spec.state_high, spec.box_dims)
    boxes, mask = _pad(boxes, n, cfg.n_avoid_max)
    return (boxes, mask, info) if return_info else (boxes, mask)


def _boxes_around_states(sampler, prepared, rows, states, lengths, spec, cfg, rng):
    """z = 0 directly: an ordinary draw whose first box is moved onto a random state s_t, t < l, a
    state apart from the goal, and narrowed so that the goal stays outside (a fallback never poses the
    infeasible "reach a goal inside the region to avoid"); boxes of the draw that hold the goal become
    copies of the first. A row whose states all coincide with its goal (in the box dims) cannot have
    both and keeps the plain rule (any state, the goal included)."""
    boxes, mask = _draw_boxes(sampler, prepared, rows, spec, cfg, rng)
    dims = list(spec.box_dims)
    s = np.asarray(states, np.float32)
    lengths = np.asarray(lengths, np.int64)
    containable = _containable(s, lengths, spec)
    R = len(lengths)
    goal = s[np.arange(R), lengths]
    to_goal = np.abs(s[..., dims] - goal[:, None, dims]).max(-1)  # (R, S) L-infinity distance in the box dims
    apart = containable & (to_goal > 2 * _MIN_CLEARANCE)
    keep_goal_out = apart.any(axis=1)
    containable = np.where(keep_goal_out[:, None], apart, containable)
    keys = np.where(containable, rng.random(containable.shape), -1.0)
    t = keys.argmax(axis=1)
    centre = s[np.arange(R), t][:, dims]
    w = boxlib.widths(boxes[:, 0])[:, spec.box_dims[0]]
    # half-width below the goal's distance: the goal stays outside in at least one box dim
    w = np.where(keep_goal_out, np.minimum(w, 2 * (to_goal[np.arange(R), t] - _MIN_CLEARANCE)), w).astype(np.float32)
    fixable = containable.any(axis=1)  # the others keep their ordinary draw, and z = 1
    boxes[:, 0] = np.where(
        fixable[:, None], boxlib.from_centroid(centre, w, spec.state_low, spec.state_high, spec.box_dims), boxes[:, 0]
    )
    if keep_goal_out.any():
        holds_goal = boxlib.contains(boxes, goal, mask) & keep_goal_out[:, None]
        boxes = np.where(holds_goal[..., None], boxes[:, :1], boxes)
    boxes = np.where(mask[..., None], boxes, boxes[:, :1])  # keep padding = box 0
    return boxes, mask


def _containable(states, lengths, spec) -> np.ndarray:
    """(R, S) bool: s_t (t <= l) can lie inside a box. A box spans the state bounds in the dimensions it
    leaves free, so a state outside them there (a maze velocity a hair past 5, one state in 200,000 of
    the random data) is in no box; a row of such states alone (a short segment) cannot have z = 0."""
    free = [i for i in range(spec.state_dim) if i not in spec.box_dims]
    s = np.asarray(states)
    ok = np.all((s[..., free] >= spec.state_low[free]) & (s[..., free] <= spec.state_high[free]), axis=-1)
    return ok & (np.arange(s.shape[1])[None, :] <= np.asarray(lengths)[:, None])


def _boxes_where_no_state_is(sampler, prepared, rows, states, lengths, spec, cfg, rng):
    """z = 1 directly: each box at one of the candidate points farthest from every state of its row
    (L-infinity distance D in the box dims), width min(w, D) so no state is inside; for a fixed-width
    sampler only candidates with D > width / 2 qualify. The sampler's own candidates come first (a
    maze box stays out of the walls); uniform points (lattice points for a discrete space) only serve
    a row none of whose sampler candidates is free."""
    R = len(rows)
    dims = list(spec.box_dims)
    n = rng.integers(cfg.n_avoid_min, cfg.n_avoid_max + 1, size=R)
    from_sampler, _ = sampler.draw(prepared, rows, np.full(R, _CANDIDATES), rng)
    uniform = rng.uniform(spec.state_low[dims], spec.state_high[dims], size=(R, _CANDIDATES, len(dims)))
    if spec.discrete:
        uniform = np.rint(uniform)  # a box on a state the trajectory never visited
    cand = np.concatenate([from_sampler, uniform.astype(np.float32)], axis=1).astype(np.float64)
    s = np.asarray(states, np.float64)[..., dims]
    valid = np.arange(s.shape[1])[None, :] <= np.asarray(lengths)[:, None]
    D = np.empty(cand.shape[:2])
    rows_per = max(1, _BLOCK // max(1, cand.shape[1] * s.shape[1] * len(dims)))
    for i in range(0, R, rows_per):
        sl = slice(i, i + rows_per)
        cheb = np.abs(cand[sl, :, None, :] - s[sl, None, :, :]).max(-1)  # (r, C, S)
        D[sl] = np.where(valid[sl, None, :], cheb, np.inf).min(-1)
    need = (sampler.fixed_width / 2 if sampler.fixed_width is not None else 0.0) + _MIN_CLEARANCE
    ok = D > need
    if not ok.any(axis=1).all():
        bad = int(np.flatnonzero(~ok.any(axis=1))[0])
        raise RelabelError(
            f"trajectory row {bad}: found no point at least {need:g} from all of its states among "
            f"{cand.shape[1]} candidates, so no box can give z = 1 (does it cover the whole state space?)"
        )
    own = np.arange(cand.shape[1])[None, :] < from_sampler.shape[1]
    own_ok = ok & own
    usable = np.where(own_ok.any(axis=1, keepdims=True), own_ok, ok)
    order = np.argsort(-np.where(usable, D, -np.inf), axis=1, kind="stable")
    n_ok = usable.sum(axis=1)
    j = np.arange(cfg.n_avoid_max)[None, :] % n_ok[:, None]  # reuse the best ones when too few are free
    pick = np.take_along_axis(order, j, axis=1)
    centre = np.take_along_axis(cand, pick[..., None], axis=1).astype(np.float32)
    dist = np.take_along_axis(D, pick, axis=1)
    w = _widths(sampler, pick.shape, cfg, rng)
    if sampler.fixed_width is None:
        w = np.minimum(w, dist).astype(np.float32)
    boxes = boxlib.from_centroid(centre, w, spec.state_low, spec.state_high, spec.box_dims)
    return _pad(boxes, n, cfg.n_avoid_max)


def relabel_to_target(
    states,
    lengths,
    want,
    sampler,
    prepared: Prepared,
    spec: ReachAvoidSpec,
    cfg: RelabelConfig,
    rng: np.random.Generator,
    prepared_rows=None,
):
    """Alg. 2 for every row at once: re-sample boxes until z == want[row], at most max_retries times,
    then build them directly. Only the rows not yet done are re-drawn.

    states (R, S, d), lengths (R,), want (R,) in {0, 1}; row r is row prepared_rows[r] of `prepared`
    (default: row r). Returns boxes (R, N, 2d), box_mask (R, N), z (R,), fallbacks (int)."""
    want = np.asarray(want, np.int64)
    R, N, d = len(want), cfg.n_avoid_max, spec.state_dim
    prow = np.arange(R) if prepared_rows is None else np.asarray(prepared_rows, np.int64)
    boxes = np.zeros((R, N, 2 * d), np.float32)
    mask = np.zeros((R, N), bool)
    pending = np.arange(R)
    goal = np.asarray(states)[pending, np.asarray(lengths, np.int64)] if cfg.goal_outside_boxes else None
    for _ in range(cfg.max_retries):
        if not len(pending):
            break
        b, m = _draw_boxes(sampler, prepared, prow[pending], spec, cfg, rng)
        z = avoid_success(states[pending], lengths[pending], b, m)
        hit = z == want[pending]
        if goal is not None:
            hit &= ~goal_inside(goal[pending], b, m)
        boxes[pending[hit]], mask[pending[hit]] = b[hit], m[hit]
        pending = pending[~hit]
    fallbacks = len(pending)
    for target, build in ((0, _boxes_around_states), (1, _boxes_where_no_state_is)):
        rows = pending[want[pending] == target]
        if len(rows):
            boxes[rows], mask[rows] = build(sampler, prepared, prow[rows], states[rows], lengths[rows], spec, cfg, rng)
    z = avoid_success(states, lengths, boxes, mask)
    # the direct builders are exact by construction; this guards that claim. A row no box can reach
    # keeps z = 1 (its ordinary draw): one rare row must not stop a training run
    wrong = z != want
    if wrong.any():  # only then: the containability test reads every state of every row
        wrong &= ~((want == 0) & ~_containable(states, lengths, spec).any(axis=1))
    if wrong.any():
        bad = int(np.flatnonzero(wrong)[0])
        raise RuntimeError(f"relabel: row {bad} ended with z={z[bad]} instead of {want[bad]} (a bug in the fallback)")
    return boxes, mask, z, fallbacks


def _redraw_where_goal_inside(boxes, mask, states, lengths, goal, sampler, prepared, spec, cfg, rng):
    """Pass one with cfg.goal_outside_boxes: rows whose boxes hold their goal are drawn again (any z),
    at most max_retries times; those left get boxes that hold no state at all (z = 1)."""
    pending = np.flatnonzero(goal_inside(goal, boxes, mask))
    for _ in range(cfg.max_retries):
        if not len(pending):
            break
        b, m = _draw_boxes(sampler, prepared, pending, spec, cfg, rng)
        ok = ~goal_inside(goal[pending], b, m)
        boxes[pending[ok]], mask[pending[ok]] = b[ok], m[ok]
        pending = pending[~ok]
    if len(pending):
        boxes[pending], mask[pending] = _boxes_where_no_state_is(
            sampler, prepared, pending, states[pending], lengths[pending], spec, cfg, rng
        )
    return boxes, mask


# -- the paired dataset ------------------------------------------------------------------------------


def relabel_paired(dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, seed: int | None = None, sampler=None) -> Prompts:
    """Alg. 1 then Alg. 2: each trajectory once with its pass-one z and once with the other z.

    `seed` defaults to cfg.seed. Deterministic for a seed. The two rows of a trajectory share the
    prefix length and goal, so a pair differs only in boxes and z."""
    check_config(cfg)
    states, lengths = _check_data(dataset, spec)
    rng = np.random.default_rng(cfg.seed if seed is None else seed)
    sampler = sampler or make_sampler(cfg.sampler, spec, dataset, cfg)
    E = len(lengths)
    length = prefix_lengths(lengths, cfg, rng)
    S = int(length.max(initial=0)) + 1
    s = np.asarray(states[:, :S], np.float32)
    prepared = sampler.prepare(s, length)
    rows = np.arange(E)
    goal = s[rows, length]
    boxes1, mask1 = _draw_boxes(sampler, prepared, rows, spec, cfg, rng)
    if cfg.goal_outside_boxes:
        boxes1, mask1 = _redraw_where_goal_inside(boxes1, mask1, s, length, goal, sampler, prepared, spec, cfg, rng)
    z1 = avoid_success(s, length, boxes1, mask1)
    boxes2, mask2, z2, fallbacks = relabel_to_target(s, length, 1 - z1, sampler, prepared, spec, cfg, rng)
    two = lambda a, b: np.concatenate([a, b])  # noqa: E731
    p = Prompts(
        traj=two(rows, rows).astype(np.int64),
        length=two(length, length),
        goal=two(goal, goal),
        boxes=two(boxes1, boxes2),
        box_mask=two(mask1, mask2),
        z=two(z1, z2),
        fallbacks=int(fallbacks),
        sampler_fallbacks=int(prepared.fallback.sum()),
    )
    if cfg.no_nook == "drop" and prepared.fallback.any():
        # a trajectory with no nook has no contour box to give; a box drawn anywhere in the workspace
        # would teach nothing about avoiding (and is mostly far away): both rows of its pair go
        keep = np.flatnonzero(~prepared.fallback)
        p = p.take(np.concatenate([keep, keep + E]))
    return p


def make_prompts(dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, seed: int | None = None, sampler=None) -> Prompts:
    """The training prompts the config asks for: the sampler's (path: on-path; otherwise the paper's
    paired dataset), plus `mix_fraction` of the total from the paper's paired relabel with
    `mix_sampler`, plus `box_free_fraction` of the total without an avoid token."""
    seed = cfg.seed if seed is None else seed
    check_config(cfg)  # shares, mixture and path settings included
    rng = np.random.default_rng([seed, 1])
    if cfg.sampler == "path":
        own = relabel_on_path(dataset, spec, cfg, seed)
    else:
        own = relabel_paired(dataset, spec, cfg, seed, sampler)
    parts, total = [own], len(own) / (1 - cfg.mix_fraction - cfg.box_free_fraction - cfg.path_fraction)
    if cfg.mix_fraction:
        mixed = relabel_paired(
            dataset,
            spec,
            dataclasses.replace(cfg, sampler=cfg.mix_sampler, mix_sampler="", mix_fraction=0.0, box_free_fraction=0.0),
            seed + 1,
        )
        k = int(round(cfg.mix_fraction * total))
        parts.append(mixed.take(rng.choice(len(mixed), k, replace=k > len(mixed))))
    if cfg.path_fraction:  # per_batch's on-path share, for relabel-stats and coverage to see
        path = relabel_on_path(dataset, spec, cfg, seed + 2)
        k = int(round(cfg.path_fraction * total))
        parts.append(path.take(rng.choice(len(path), k, replace=k > len(path))))
    if cfg.box_free_fraction:
        parts.append(box_free(dataset, spec, cfg, int(round(cfg.box_free_fraction * total)), rng, cfg.n_avoid_max))
    return concat_prompts(parts) if len(parts) > 1 else own


def relabel_examples(dataset, spec: ReachAvoidSpec, cfg: RelabelConfig, n: int = 16, seed: int | None = None) -> dict:
    """A pass-one relabel of `n` random trajectories with everything it was based on, for drawing
    (radt.record.hulls): `traj`, `length`, `boxes`, `box_mask`, `z` and `info`, the sampler's info with
    `hulls`, one dict per trajectory (`points`, `centroids`, and for the contour sampler the hulls,
    nooks and border points)."""
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"relabel samples: n={n!r}; expected an integer >= 1")
    check_config(cfg)
    states, lengths = _check_data(dataset, spec)
    rng = np.random.default_rng(cfg.seed if seed is None else seed)
    if cfg.sampler == "path":
        return _path_examples(dataset, spec, cfg, n, rng)
    sampler = make_sampler(cfg.sampler, spec, dataset, cfg)
    traj = np.sort(rng.choice(len(lengths), size=min(n, len(lengths)), replace=False))
    length = prefix_lengths(lengths[traj], cfg, rng)
    s = np.asarray(states[traj], np.float32)
    prepared = sampler.prepare(s, length, keep_info=True)
    boxes, mask, info = _draw_boxes(sampler, prepared, np.arange(len(traj)), spec, cfg, rng, return_info=True)
    if "hulls" not in info:  # samplers that do not look at the trajectory: its points and the centroids
        dims = list(spec.box_dims)
        info["hulls"] = [
            {"points": s[i, : length[i] + 1][:, dims], "centroids": boxlib.centroid(boxes[i][mask[i]])[:, dims]}
            for i in range(len(traj))
        ]
    return {
        "traj": traj,
        "length": length,
        "boxes": boxes,
        "box_mask": mask,
        "z": avoid_success(s, length, boxes, mask),
        "info": info,
    }


def _path_examples(dataset, spec, cfg, n, rng) -> dict:
    """relabel_examples for the on-path prompts: `n` of them (z = 1 and z = 0 alike), each with its
    window's points and box centroids (no hulls: this sampler draws none)."""
    p = relabel_on_path(dataset, spec, cfg, int(rng.integers(1 << 31)))
    p = p.take(np.sort(rng.choice(len(p), size=min(n, len(p)), replace=False)))
    dims = list(spec.box_dims)
    states = np.asarray(dataset.states)
    hulls = [
        {"points": states[t, a : a + l + 1][:, dims], "centroids": boxlib.centroid(b[m])[:, dims]}
        for t, a, l, b, m in zip(p.traj, p.start, p.length, p.boxes, p.box_mask)
    ]
    return {
        "traj": p.traj,
        "length": p.length,
        "boxes": p.boxes,
        "box_mask": p.box_mask,
        "z": p.z,
        "info": {"sampler": "path", "hulls": hulls},
    }


# -- batches -----------------------------------------------------------------------------------------


class BatchSampler:
    """Training batches of relabeled trajectories, right-padded, as numpy arrays (the contract's dict).

    mode "paired" (the paper): the paired dataset is relabeled once (with cfg.seed, or `prompts` is
    given) and rows are drawn uniformly with replacement, as MGPO draws trajectories.
    mode "per_batch" (OGBench-style): drawn trajectories are relabeled afresh every batch, each row
    with a random target z in {0, 1}, by the same Alg. 2 logic; with relabel.path_fraction (ours) that
    share of every batch is drawn from on-path prompts made once (radt.data.on_path), with
    relabel.box_free_fraction (ours) that share has no avoid token (on_path.box_free).
    `seed` drives the batch stream (and per_batch relabels); `state_dict()` resumes it exactly.
    pad_to "dataset" pads every batch to the dataset's T (fixed shapes), "batch" to its longest row.
    """

    def __init__(
        self,
        dataset,
        spec: ReachAvoidSpec,
        cfg: RelabelConfig,
        seed: int = 0,
        prompts: Prompts | None = None,
        pad_to: str = "dataset",
        context_len: int = 0,
        with_ahead: bool = True,
    ):
        check_config(cfg)
        if pad_to not in ("dataset", "batch"):
            raise RelabelError(f"pad_to: {pad_to!r}; expected dataset or batch")
        if context_len and cfg.mode != "per_batch":
            raise RelabelError(f"context_len={context_len} needs relabel.mode=per_batch, got {cfg.mode!r}")
        self.context_len = int(context_len)
        self.with_ahead = with_ahead  # `ahead` costs a segment-box test per step and box; only its loss weight reads it
        self.states, self.lengths = _check_data(dataset, spec)
        self.actions = dataset.actions
        self._dataset = dataset  # per_batch box-free rows are drawn from it (on_path.box_free)
        self.spec, self.cfg, self.pad_to = spec, cfg, pad_to
        # discrete `ahead` reads the data's transition graph: made (or found in its cache) once, here
        self._graph = state_graph(self.states, self.lengths) if with_ahead and spec.discrete else None
        self.T = self.states.shape[1] - 1
        if self.actions.shape[:2] != (self.states.shape[0], self.T):
            raise RelabelError(
                f"dataset.actions: expected leading shape ({self.states.shape[0]}, {self.T}), got {self.actions.shape}"
            )
        self.rng = np.random.default_rng(seed)
        self.sampler = None if cfg.sampler == "path" else make_sampler(cfg.sampler, spec, dataset, cfg)
        self.prompts = None
        self.fallbacks = 0
        self._prepared_all = None  # per_batch without random prefixes: the hulls never change, make them once
        if cfg.mode == "paired":
            self.prompts = prompts if prompts is not None else make_prompts(dataset, spec, cfg, cfg.seed, self.sampler)
            if cfg.z_one_only:
                self.prompts = self.prompts.take(np.flatnonzero(self.prompts.z == 1))
            if len(self.prompts) == 0:
                raise RelabelError("BatchSampler: no prompts to draw from (empty dataset?)")
            if self.prompts.boxes.shape[1:] != (cfg.n_avoid_max, 2 * spec.state_dim):
                raise RelabelError(
                    f"prompts.boxes: expected (P, {cfg.n_avoid_max}, {2 * spec.state_dim}) for this config, "
                    f"got {self.prompts.boxes.shape}"
                )
            self.fallbacks = self.prompts.fallbacks
        elif prompts is not None:
            raise RelabelError("BatchSampler: prompts are only used in mode paired; per_batch relabels every batch")
        # per_batch + path_fraction: on-path prompts (windows with their own timesteps) made once, a fixed
        # share of every batch drawn from them
        self.path_pool = None
        if cfg.mode == "per_batch" and cfg.path_fraction:
            if self.context_len:
                raise RelabelError(
                    "relabel.path_fraction with model.context_len: an on-path window restarts its "
                    "timesteps at 0, a context segment keeps its place; use one or the other"
                )
            self.path_pool = relabel_on_path(dataset, spec, cfg, cfg.seed + 2)
            if len(self.path_pool) == 0:
                raise RelabelError(
                    "relabel.path_fraction: the on-path relabel kept no prompts (no window had both "
                    "values of z in any geometry bin); widen path_max_len or w_max"
                )

    def sample(self, batch_size: int) -> dict[str, np.ndarray]:
        if batch_size < 1:
            raise RelabelError(f"batch_size: must be >= 1, got {batch_size}")
        if self.prompts is not None:
            p = self.prompts.take(self.rng.integers(0, len(self.prompts), size=batch_size))
            return self._assemble(p.traj, p.length, p.goal, p.boxes, p.box_mask, p.z, p.start)
        # fixed counts, so that a batch always holds every kind asked for (and at least one fresh row)
        n_path = (
            min(int(round(self.cfg.path_fraction * batch_size)), batch_size - 1) if self.path_pool is not None else 0
        )
        n_free = min(int(round(self.cfg.box_free_fraction * batch_size)), batch_size - 1 - n_path)
        fresh = self._per_batch(batch_size - n_path - n_free)
        parts = []
        if n_path:
            parts.append(self.path_pool.take(self.rng.integers(0, len(self.path_pool), size=n_path)))
        if n_free:  # "just reach the goal", the prompt a goal-only evaluation poses (no avoid token)
            parts.append(box_free(self._dataset, self.spec, self.cfg, n_free, self.rng, self.cfg.n_avoid_max))
        for p in parts:
            fresh = [
                np.concatenate([a, b])
                for a, b in zip(fresh, (p.traj, p.length, p.goal, p.boxes, p.box_mask, p.z, p.start))
            ]
        return self._assemble(*fresh)

    def _per_batch(self, batch_size: int) -> tuple:
        """`batch_size` rows relabelled afresh by Alg. 2, each to a random target z: (traj, length, goal,
        boxes, box_mask, z, start)."""
        traj = self.rng.integers(0, len(self.lengths), size=batch_size)
        start = np.zeros(batch_size, np.int64)
        if self.context_len:  # segments s_start.. that start anywhere, relabelled as trajectories
            start = self.rng.integers(0, self.lengths[traj])
        length = prefix_lengths(self.lengths[traj] - start, self.cfg, self.rng)
        idx = np.minimum(start[:, None] + np.arange(self.T + 1)[None], self.T)
        s = np.asarray(self.states[traj[:, None], idx], np.float32)
        if self.cfg.random_prefix or self.context_len:
            prepared, rows = self.sampler.prepare(s, length), None
        else:
            if self._prepared_all is None:
                self._prepared_all = self.sampler.prepare(self.states, self.lengths)
            prepared, rows = self._prepared_all, traj
        want = np.ones(batch_size, np.int64) if self.cfg.z_one_only else self.rng.integers(0, 2, size=batch_size)
        boxes, box_mask, z, fb = relabel_to_target(
            s, length, want, self.sampler, prepared, self.spec, self.cfg, self.rng, prepared_rows=rows
        )
        self.fallbacks += fb
        goal = s[np.arange(batch_size), length]
        return traj, length, goal, boxes, box_mask, z, start

    def _assemble(self, traj, length, goal, boxes, box_mask, z, start) -> dict[str, np.ndarray]:
        K = self.context_len
        if K:  # the model sees the segment's first K steps; goal, boxes and z describe all `length`
            length = np.minimum(length, K)
        T = (K or self.T) if self.pad_to == "dataset" else int(length.max())
        traj_mask = np.arange(T)[None, :] < length[:, None]
        if start.any():  # windows (on-path prompts, segments): steps start..start+T-1, held inside the trajectory
            idx = np.minimum(start[:, None] + np.arange(T)[None], self.T - 1)
            states = np.asarray(self.states[traj[:, None], idx], np.float32)
            actions = np.asarray(self.actions[traj[:, None], idx])
        else:
            states = np.asarray(self.states[traj, :T], np.float32)
            actions = np.asarray(self.actions[traj, :T])
        states[~traj_mask] = 0.0
        actions = actions.astype(np.int64 if self.spec.discrete else np.float32, copy=False)
        actions[~traj_mask] = 0
        return {
            "states": states,
            "actions": actions,
            # a segment's steps keep their place in the episode (Decision Transformer's timesteps), as a
            # sliding window's do in a rollout; on-path windows count from their own start
            "timesteps": np.broadcast_to(
                (start[:, None] if K else 0) + np.arange(T, dtype=np.int64), (len(traj), T)
            ).copy(),
            "traj_mask": traj_mask,
            "goal": np.asarray(goal, np.float32),
            "boxes": np.asarray(boxes, np.float32),
            "box_mask": np.asarray(box_mask, bool),
            "z": np.asarray(z, np.int64),
            "k": avoid_labels(states, length, boxes, box_mask),
            **({"ahead": self._ahead(states, length, goal, boxes, box_mask)} if self.with_ahead else {}),
            "traj": np.asarray(traj, np.int64),  # which dataset row each batch row is (for recording, checks)
            "start": np.asarray(start, np.int64),  # and the first step of its window there
        }

    def _ahead(self, states, length, goal, boxes, box_mask) -> np.ndarray:
        """The steps train.box_ahead_weight weighs: a box on the straight way to the goal (continuous
        states), or an avoid state one data transition away (discrete: the data's graph)."""
        if self.spec.discrete:
            return box_one_step_ahead(self._graph, states, length, boxes, box_mask)
        return box_ahead(states, length, goal, boxes, box_mask, self.spec.box_dims)

    def _n_prompts(self) -> int:
        pool = self.prompts if self.prompts is not None else self.path_pool
        return 0 if pool is None else len(pool)

    def state_dict(self) -> dict:
        return {
            "rng": self.rng.bit_generator.state,
            "mode": self.cfg.mode,
            "n_prompts": self._n_prompts(),
            "fallbacks": int(self.fallbacks),
        }

    def load_state_dict(self, state: dict) -> None:
        n = self._n_prompts()
        if state.get("mode") != self.cfg.mode or int(state.get("n_prompts", -1)) != n:
            raise RelabelError(
                f"BatchSampler.load_state_dict: saved for mode={state.get('mode')!r} with {state.get('n_prompts')} "
                f"prompts, this sampler is mode={self.cfg.mode!r} with {n}; resume with the same data and relabel config"
            )
        self.rng.bit_generator.state = state["rng"]
        self.fallbacks = int(state.get("fallbacks", 0))


# -- stats -------------------------------------------------------------------------------------------


def relabel_stats(dataset, spec: ReachAvoidSpec, cfg: RelabelConfig) -> dict:
    """Relabel `dataset` into the training prompts (seed cfg.seed) and describe the result: z balance,
    box counts and widths, fallback rates, time taken. Plain JSON-able data."""
    t0 = time.perf_counter()
    sampler = None if cfg.sampler == "path" else make_sampler(cfg.sampler, spec, dataset, cfg)
    p = make_prompts(dataset, spec, cfg, cfg.seed, sampler)
    seconds = time.perf_counter() - t0
    E = len(p) // 2
    w = boxlib.widths(p.boxes)[..., list(spec.box_dims)].max(-1)[p.box_mask]
    counts = p.box_mask.sum(1)
    q = np.quantile(w, [0.0, 0.5, 1.0]) if w.size else np.zeros(3)
    goal_in = goal_inside(p.goal, p.boxes, p.box_mask)
    return {
        "sampler": cfg.sampler,
        "env": spec.name,
        "trajectories": E,
        "prompts": len(p),
        "steps_used": int(p.length[:E].sum()),
        "z1_pass_one": float(p.z[:E].mean()) if E else 0.0,
        "z1_paired": float(p.z.mean()) if E else 0.0,
        "box_counts": {int(k): int(v) for k, v in zip(*np.unique(counts, return_counts=True))},
        "box_width": {
            "min": float(q[0]),
            "median": float(q[1]),
            "max": float(q[2]),
            "mean": float(w.mean()) if w.size else 0.0,
        },
        "width_rule": (
            f"fixed {sampler.fixed_width:g} (2 x state_margin)"
            if sampler.fixed_width is not None
            else f"U[0, {cfg.w_max:g})"
        ),
        "goal_inside_rate": float(goal_in.mean()) if len(p) else 0.0,  # prompts whose goal lies in a box
        "fallbacks": int(p.fallbacks),
        "fallback_rate": p.fallbacks / E if E else 0.0,
        "sampler_fallbacks": int(p.sampler_fallbacks),
        # with no_nook=drop those rows are not among the E left: rate over all the sampler saw
        "sampler_fallback_rate": (
            p.sampler_fallbacks / (E + (p.sampler_fallbacks if cfg.no_nook == "drop" else 0)) if E else 0.0
        ),
        "no_nook": cfg.no_nook,
        "seconds": seconds,
        "trajectories_per_second": E / seconds if seconds > 0 else float("inf"),
    }


def format_relabel_stats(d: dict) -> str:
    counts = ", ".join(f"{k}: {v}" for k, v in d["box_counts"].items())
    w = d["box_width"]
    fb_what = (
        ("no nook: pair dropped" if d.get("no_nook") == "drop" else "no nook, drew uniformly")
        if d["sampler"] == "contour"
        else "sampler could not serve"
    )
    lines = [
        f"relabel  {d['env']}  sampler={d['sampler']}",
        f"  trajectories      {d['trajectories']}  ->  {d['prompts']} prompts (paired), {d['steps_used']} steps",
        f"  z = 1             pass one {d['z1_pass_one']:.1%}   paired {d['z1_paired']:.1%}",
        f"  boxes per prompt  {counts}",
        f"  box width         {d['width_rule']}: min {w['min']:.4g}  median {w['median']:.4g}  "
        f"mean {w['mean']:.4g}  max {w['max']:.4g}",
        f"  goal inside a box {d['goal_inside_rate']:.1%} of prompts (infeasible tasks; relabel.goal_outside_boxes rejects them)",
        f"  pass-two fallback {d['fallbacks']} ({d['fallback_rate']:.2%}): box built directly after max_retries",
        f"  sampler fallback  {d['sampler_fallbacks']} ({d['sampler_fallback_rate']:.2%}): {fb_what}",
        f"  time              {d['seconds']:.2f} s  ({d['trajectories_per_second']:.0f} trajectories/s)",
    ]
    return "\n".join(lines)
