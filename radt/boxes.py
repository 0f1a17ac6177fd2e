"""Avoid boxes: the paper's vector b = [l_1..l_d, u_1..u_d] in the policy's state space.

Every avoid region in radt-lab, whatever its native shape (a Fetch cube, a maze circle, a Boolean
state), reaches the policy as such a vector. Containment is inclusive on both faces and vectorised:
states of any leading shape against any number of boxes.

Dimensions a box does not constrain take the environment's declared (finite) state bounds, never
+-inf: the network embeds these numbers.
"""

from __future__ import annotations

import numpy as np


class BoxError(ValueError):
    """A box vector that is not a valid avoid box."""


def split(boxes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 2d) boxes -> (lower (..., d), upper (..., d))."""
    boxes = np.asarray(boxes)
    d = boxes.shape[-1] // 2
    return boxes[..., :d], boxes[..., d:]


def validate(boxes, state_dim: int, name: str = "avoid_boxes") -> np.ndarray:
    """Check boxes of shape (2d,) or (n, 2d); return them as float32 (n, 2d).

    Raises BoxError naming the box index and the offending value.
    """
    arr = np.asarray(boxes, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2:
        raise BoxError(f"{name}: expected shape (n, {2 * state_dim}) or ({2 * state_dim},), got {arr.shape}")
    if arr.shape[1] != 2 * state_dim:
        raise BoxError(
            f"{name}: each box must have 2*d = {2 * state_dim} numbers [lower..., upper...], got {arr.shape[1]}"
        )
    for i, box in enumerate(arr):
        if not np.all(np.isfinite(box)):
            bad = box[~np.isfinite(box)][0]
            raise BoxError(f"{name}[{i}]: every bound must be finite, got {bad}")
        lo, hi = box[:state_dim], box[state_dim:]
        if np.any(lo > hi):
            j = int(np.argmax(lo > hi))
            raise BoxError(f"{name}[{i}]: lower bound {lo[j]} > upper bound {hi[j]} in dimension {j}")
    return arr.astype(np.float32)


def contains(boxes: np.ndarray, states: np.ndarray, box_mask: np.ndarray | None = None) -> np.ndarray:
    """Which states lie inside which boxes, faces included.

    boxes:  (..., n, 2d)   states: (..., d)  (leading shapes broadcast against each other)
    box_mask: optional (..., n) bool; masked-out (padding) boxes contain nothing.
    returns (..., n) bool.
    """
    boxes = np.asarray(boxes)
    states = np.asarray(states)
    lo, hi = split(boxes)
    s = states[..., None, :]
    inside = np.all((s >= lo) & (s <= hi), axis=-1)
    if box_mask is not None:
        inside &= np.asarray(box_mask, dtype=bool)
    return inside


def inside_any(boxes: np.ndarray, states: np.ndarray, box_mask: np.ndarray | None = None) -> np.ndarray:
    """(..., d) states -> (...,) bool: inside at least one (unmasked) box."""
    return contains(boxes, states, box_mask).any(axis=-1)


def from_centroid(
    centroid,
    width,
    state_low: np.ndarray,
    state_high: np.ndarray,
    box_dims=None,
) -> np.ndarray:
    """A box of `width` (scalar or per constrained dim) centred on `centroid`.

    centroid: (..., k) with k = len(box_dims), or (..., d) (then only box_dims are read).
    Dimensions outside `box_dims` take the state bounds. Returns (..., 2d) float32.
    """
    state_low = np.asarray(state_low, dtype=np.float32)
    state_high = np.asarray(state_high, dtype=np.float32)
    d = state_low.shape[0]
    dims = np.arange(d) if box_dims is None else np.asarray(box_dims)
    c = np.asarray(centroid, dtype=np.float32)
    if c.shape[-1] == d and len(dims) != d:
        c = c[..., dims]
    if c.shape[-1] != len(dims):
        raise BoxError(f"centroid: expected {len(dims)} or {d} coordinates, got {c.shape[-1]}")
    w = np.asarray(width, dtype=np.float32)
    if np.any(~np.isfinite(w)) or np.any(w < 0):
        raise BoxError(f"width: must be finite and >= 0, got {width}")
    if w.ndim and w.shape == c.shape[:-1]:
        w = w[..., None]  # one width per box, the same in every constrained dimension
    try:
        np.broadcast_shapes(w.shape, c.shape)
    except ValueError:
        raise BoxError(
            f"width: expected a scalar, one per box or {len(dims)} per dimension, got shape {w.shape}"
        ) from None
    half = w / 2
    lead = c.shape[:-1]
    lo = np.broadcast_to(state_low, lead + (d,)).copy()
    hi = np.broadcast_to(state_high, lead + (d,)).copy()
    lo[..., dims] = c - half
    hi[..., dims] = c + half
    return np.concatenate([lo, hi], axis=-1).astype(np.float32)


def centroid(boxes: np.ndarray) -> np.ndarray:
    lo, hi = split(boxes)
    return (lo + hi) / 2


def widths(boxes: np.ndarray) -> np.ndarray:
    lo, hi = split(boxes)
    return hi - lo


def from_state(state, margin: float = 0.001) -> np.ndarray:
    """A discrete state as a box: [s - margin, s + margin] (paper appendix C.2, epsilon = 0.001)."""
    s = np.asarray(state, dtype=np.float32)
    return np.concatenate([s - margin, s + margin], axis=-1)


def segment_crosses(lo: np.ndarray, hi: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(...,) bool: the straight segment p0 -> p1 meets the closed box [lo, hi] (all (..., k)).

    The slab test: per axis the segment is inside the slab for t in [min(t1, t2), max(t1, t2)] with
    t1 = (lo - p0) / d, t2 = (hi - p0) / d; it meets the box when those intervals, clipped to [0, 1],
    overlap. An axis with d = 0 is inside the slab for every t when p0 lies in it, never otherwise."""
    lo, hi, p0, p1 = (np.asarray(a, np.float64) for a in (lo, hi, p0, p1))
    d = p1 - p0
    flat = np.abs(d) < 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - p0) / np.where(flat, 1.0, d)
        t2 = (hi - p0) / np.where(flat, 1.0, d)
    in_slab = (p0 >= lo) & (p0 <= hi)
    enter = np.where(flat, np.where(in_slab, 0.0, np.inf), np.minimum(t1, t2))
    leave = np.where(flat, np.where(in_slab, 1.0, -np.inf), np.maximum(t1, t2))
    return np.maximum(enter.max(-1), 0.0) <= np.minimum(leave.min(-1), 1.0)


def segment_distance(c: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """(...,) Euclidean distance from points c to the segments p0 -> p1 (all (..., k))."""
    c, p0, p1 = (np.asarray(a, np.float64) for a in (c, p0, p1))
    d = p1 - p0
    dd = (d * d).sum(-1)
    t = np.clip(((c - p0) * d).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
    return np.linalg.norm(c - (p0 + t[..., None] * d), axis=-1)


def pad_boxes(box_list: list[np.ndarray], free_box: np.ndarray, min_n: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Stack per-episode (n_i, 2d) boxes into (B, N, 2d) with a mask; N >= min_n so an episode with no
    box still has one (masked) slot, which the model never attends to. Padding slots hold the free
    box (the state bounds: a box that constrains nothing), so even an unmasked read is harmless."""
    n = max([len(b) for b in box_list] + [min_n])
    boxes = np.tile(np.asarray(free_box, np.float32), (len(box_list), n, 1))
    mask = np.zeros((len(box_list), n), bool)
    for i, b in enumerate(box_list):
        boxes[i, : len(b)] = b
        mask[i, : len(b)] = True
    return boxes, mask
