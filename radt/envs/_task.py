"""What the three reach-avoid environments share: checking reset options and task values, and the
per-step `info` dict of the contract (docs/CONTRACTS.md, radt.envs).

Everything here runs at reset time, never per step, except `step_info`, which only packs arrays.
"""

from __future__ import annotations

import numpy as np

from radt import boxes as _boxes


def check_options(options: dict | None, allowed: tuple[str, ...], env_name: str) -> dict:
    """A copy of `options` ({} for None); an unknown key is an error, so a typo never goes unnoticed."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise ValueError(f"{env_name}: reset options must be a dict, got {type(options).__name__}")
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(f"{env_name}: unknown reset option(s) {unknown}; allowed: {sorted(allowed)}")
    return dict(options)


def exclusive(options: dict, keys: tuple[str, ...], env_name: str) -> None:
    """At most one way of posing the avoid regions per reset."""
    given = [k for k in keys if options.get(k) is not None]
    if len(given) > 1:
        raise ValueError(f"{env_name}: reset options {given} each pose the avoid regions; give only one")


def vector(value, size: int | tuple[int, ...], name: str) -> np.ndarray:
    """`value` as a finite float64 array of one of the allowed sizes (an int or a tuple of ints)."""
    sizes = (size,) if isinstance(size, int) else tuple(size)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected {' or '.join(map(str, sizes))} numbers, got {value!r}") from None
    if arr.ndim != 1 or arr.shape[0] not in sizes:
        raise ValueError(f"{name}: expected a vector of {' or '.join(map(str, sizes))} numbers, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: every value must be finite, got {arr.tolist()}")
    return arr


def points(value, k: int, name: str) -> np.ndarray:
    """(n, k) finite float64 points; a single (k,) point becomes (1, k); n may be 0."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1 and arr.shape[0] == k:
        arr = arr[None]
    if arr.size == 0:
        arr = arr.reshape(0, k)
    if arr.ndim != 2 or arr.shape[1] != k:
        raise ValueError(f"{name}: expected shape (n, {k}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: every value must be finite")
    return arr


def check_in_bounds(x: np.ndarray, low: np.ndarray, high: np.ndarray, name: str) -> None:
    """A goal or start outside the declared state bounds is a task the policy has never seen."""
    bad = (x < low) | (x > high)
    if np.any(bad):
        j = int(np.argmax(bad))
        raise ValueError(
            f"{name}: value {float(x[j]):.4g} in dimension {j} lies outside the state bounds "
            f"[{float(low[j]):.4g}, {float(high[j]):.4g}]; allowed: {low.tolist()} .. {high.tolist()}"
        )


def check_width(width, name: str = "box_width") -> float:
    try:
        w = float(width)
    except (TypeError, ValueError):
        w = float("nan")
    if not np.isfinite(w) or w <= 0:
        raise ValueError(f"{name}: must be a finite number > 0, got {width!r}")
    return w


def check_count(n, name: str) -> int:
    if (
        isinstance(n, (bool, np.bool_))
        or not isinstance(n, (int, float, np.integer, np.floating))
        or not np.isfinite(n)
        or n != int(n)
        or n < 0
    ):
        raise ValueError(f"{name}: must be an integer >= 0, got {n!r}")
    return int(n)


def policy_boxes(value, state_dim: int) -> np.ndarray:
    """(n, 2 d_s) float32 boxes from the `avoid_boxes` option; an empty list is no avoid region."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2 * state_dim), np.float32)
    return _boxes.validate(arr, state_dim)


def frozen(a, dtype=np.float32) -> np.ndarray:
    """A read-only copy: the task's arrays are fixed for the episode."""
    out = np.array(a, dtype=dtype)
    out.flags.writeable = False
    return out


def step_info(cost: bool, success: bool, inside: np.ndarray, task: dict) -> dict:
    """The contract's info; fresh copies, since callers keep what each step returns."""
    return {
        "cost": float(cost),
        "is_success": bool(success),
        "avoid_boxes": task["avoid_boxes"].copy(),
        "goal_state": task["goal_state"].copy(),
        "inside": inside,
    }
