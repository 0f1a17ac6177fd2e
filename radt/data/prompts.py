"""The prompt records of relabeling and their labels: what every relabel path (Algorithms 1-2, the
on-path prompts) produces and what a training batch is built from.

    Prompts      one row per training prompt: trajectory window, goal, avoid boxes, z
    avoid_success, avoid_labels, box_ahead, goal_inside    labels computed from states and boxes
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from radt import boxes as boxlib
from radt.config import ConfigError, RelabelConfig
from radt.envs import ReachAvoidSpec

# cap on elements of one (rows, steps, boxes, d) containment block, to keep memory flat
_BLOCK = 1 << 23


class RelabelError(ValueError):
    """Input the relabeler cannot turn into prompts (shapes, lengths, settings)."""


@dataclass
class Prompts:
    """The paired dataset's prompts. Rows [0, E) are pass one, rows [E, 2E) pass two (same order)."""

    traj: np.ndarray  # (P,) int64 index into the dataset
    length: np.ndarray  # (P,) int64 steps used: the trajectory is states[traj, :length + 1]
    goal: np.ndarray  # (P, d_s) float32 = states[traj, length]
    boxes: np.ndarray  # (P, N, 2 d_s) float32
    box_mask: np.ndarray  # (P, N) bool
    z: np.ndarray  # (P,) int64
    fallbacks: int = 0  # pass-two rows whose box was built directly after max_retries
    sampler_fallbacks: int = 0  # trajectories the sampler could not serve (contour: no nook) and drew uniformly
    # (P,) int64 first step of the prompt's window: the trajectory is states[traj, start:start + length + 1]
    # (the on-path sampler's sub-windows; None: 0 for every row, Algorithms 1-2's whole prefixes)
    start: np.ndarray | None = None

    def __post_init__(self):
        if self.start is None:
            self.start = np.zeros(len(self.traj), np.int64)

    def __len__(self) -> int:
        return int(self.traj.shape[0])

    def take(self, idx) -> "Prompts":
        idx = np.asarray(idx)
        return Prompts(
            traj=self.traj[idx],
            length=self.length[idx],
            goal=self.goal[idx],
            boxes=self.boxes[idx],
            box_mask=self.box_mask[idx],
            z=self.z[idx],
            fallbacks=self.fallbacks,
            sampler_fallbacks=self.sampler_fallbacks,
            start=self.start[idx],
        )


def concat_prompts(parts: list[Prompts]) -> Prompts:
    """One Prompts of several (the same box slots N); fallback counts add up."""
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return Prompts(
        traj=cat("traj"),
        length=cat("length"),
        goal=cat("goal"),
        boxes=cat("boxes"),
        box_mask=cat("box_mask"),
        z=cat("z"),
        start=cat("start"),
        fallbacks=sum(p.fallbacks for p in parts),
        sampler_fallbacks=sum(p.sampler_fallbacks for p in parts),
    )


# -- checks ------------------------------------------------------------------------------------------


def check_config(cfg: RelabelConfig) -> None:
    """RelabelConfig.check (the one check of these settings), as a RelabelError."""
    try:
        cfg.check()
    except ConfigError as e:
        raise RelabelError(str(e)) from None


def _check_data(dataset, spec: ReachAvoidSpec) -> tuple[np.ndarray, np.ndarray]:
    states, lengths = dataset.states, np.asarray(dataset.lengths)
    if states.ndim != 3 or states.shape[2] != spec.state_dim:
        raise RelabelError(f"dataset.states: expected (E, T+1, {spec.state_dim}) for {spec.name}, got {states.shape}")
    T = states.shape[1] - 1
    if lengths.shape != (states.shape[0],):
        raise RelabelError(f"dataset.lengths: expected ({states.shape[0]},), got {lengths.shape}")
    if lengths.size and (lengths.min() < 1 or lengths.max() > T):
        bad = int(np.flatnonzero((lengths < 1) | (lengths > T))[0])
        raise RelabelError(f"dataset.lengths[{bad}] = {lengths[bad]}: every trajectory needs 1..{T} steps")
    return states, lengths.astype(np.int64)


def inside_steps(states, n_valid, boxes, box_mask) -> np.ndarray:
    """(E, S) bool: s_t inside any unmasked box of its row, for t < n_valid[e]; False past it.

    states (E, S, d), n_valid (E,), boxes (E, N, 2d), box_mask (E, N). Blocked over rows."""
    states = np.asarray(states)
    n_valid = np.asarray(n_valid, np.int64)
    E, S, d = states.shape
    S_used = int(min(S, n_valid.max(initial=0)))
    out = np.zeros((E, S), bool)
    if S_used == 0:
        return out
    rows = max(1, _BLOCK // max(1, S_used * boxes.shape[1] * d))
    t = np.arange(S_used)
    for i in range(0, E, rows):
        sl = slice(i, i + rows)
        hit = boxlib.inside_any(boxes[sl][:, None], states[sl, :S_used], box_mask[sl][:, None])
        out[sl, :S_used] = hit & (t[None, :] < n_valid[sl, None])
    return out


def avoid_success(states, lengths, boxes, box_mask) -> np.ndarray:
    """z (E,) int64: 1 iff none of s_0..s_lengths[e] (goal state included) is inside any box."""
    return (~inside_steps(states, np.asarray(lengths) + 1, boxes, box_mask).any(axis=1)).astype(np.int64)


def box_ahead(states, lengths, goal, boxes, box_mask, box_dims) -> np.ndarray:
    """(E, S) float32: 1 where s_t (t < lengths[e]) lies outside every box and the straight segment
    s_t -> goal crosses one: the steps whose actions show what to do with a box in the way."""
    dims = list(box_dims)
    s = np.asarray(states)[..., dims]
    lo, hi = boxlib.split(np.asarray(boxes))
    lo, hi = lo[..., dims][:, None], hi[..., dims][:, None]  # (E, 1, N, k)
    g = np.asarray(goal)[:, None, None, dims]
    cross = boxlib.segment_crosses(lo, hi, s[:, :, None], g) & np.asarray(box_mask)[:, None]
    inside = boxlib.contains(np.concatenate([lo, hi], -1), s, np.asarray(box_mask)[:, None])  # (E, S, N)
    real = np.arange(s.shape[1])[None, :] < np.asarray(lengths)[:, None]
    return (real & cross.any(-1) & ~inside.any(-1)).astype(np.float32)


def avoid_labels(states, lengths, boxes, box_mask) -> np.ndarray:
    """k (E, S) float32: 1 iff s_t is outside every box, for t < lengths[e]; 0 on padding."""
    lengths = np.asarray(lengths, np.int64)
    inside = inside_steps(states, lengths, boxes, box_mask)
    real = np.arange(np.asarray(states).shape[1])[None, :] < lengths[:, None]
    return (real & ~inside).astype(np.float32)


def goal_inside(goal, boxes, box_mask) -> np.ndarray:
    """(R,) bool: each row's goal (R, d) lies inside one of its boxes."""
    return boxlib.contains(boxes, goal, box_mask).any(axis=-1)


def prefix_lengths(lengths, cfg: RelabelConfig, rng: np.random.Generator) -> np.ndarray:
    """Steps used per trajectory: all of them, or (random_prefix) l in {min(min_prefix, length)..length},
    uniform (MGPO) or log-uniform (`prefix_sampling`): P(l) proportional to 1/l favours short prefixes,
    whose last actions are nearly determined by the goal, where a random policy's long prefixes say
    little about it. A `last_state_fraction` share of the draws keeps the whole trajectory."""
    lengths = np.asarray(lengths, np.int64)
    if not cfg.random_prefix:
        return lengths.copy()
    low = np.minimum(cfg.min_prefix, lengths)
    if cfg.prefix_sampling == "uniform":
        drawn = rng.integers(low, lengths + 1)
    else:
        # log-uniform on [low, length + 1): floor(exp(U(log low, log(length + 1))))
        u = rng.uniform(np.log(low), np.log(lengths + 1))
        drawn = np.clip(np.floor(np.exp(u)).astype(np.int64), low, lengths)
    if cfg.last_state_fraction:
        drawn = np.where(rng.random(lengths.shape) < cfg.last_state_fraction, lengths, drawn)
    return drawn


def window_lengths(lengths: np.ndarray, cfg: RelabelConfig, rng: np.random.Generator) -> np.ndarray:
    """Log-uniform window lengths in [path_min_len, path_max_len], cut to each trajectory's length
    (the on-path prompts' windows, continuous and discrete alike)."""
    hi = np.minimum(cfg.path_max_len, lengths)
    lo = np.minimum(cfg.path_min_len, hi)
    u = rng.uniform(np.log(lo), np.log(hi + 1))
    return np.clip(np.floor(np.exp(u)).astype(np.int64), lo, hi)
