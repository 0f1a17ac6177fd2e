"""Hostile prompts against the one prompt check (radt.policy.check_prompt, behind Policy.reset and
evaluate.rollout's z check), counting silent changes and raw numpy errors (#28.4).

    .venv/bin/python scripts/prompt_fuzz_probe.py --n 10000          # prints the counts, exit 1 if any

A prompt is goal (B, d_s), boxes (B, N, 2 d_s), box_mask (B, N) bool and z; each fuzzed prompt breaks one
of them in one way: another dtype (complex, datetime, timedelta, object, string, None inside), a ragged
nested list, a wrong shape, a hostile value (NaN, inf, 1e30, z 0.5 / 0.999 / 1.5 / 1+1j), or nothing.
Every prompt must be either
  - accepted, and returned as exactly its own values (float32 of the goal and boxes, z as 0/1): no
    imaginary part dropped, no "1.0" string parsed, no 0.999 rounded; or
  - refused with radt's own error (PromptError, BoxError: ValueErrors whose message starts with the
    field's name), never numpy's ("setting an array element with a sequence", "could not convert").
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from radt.boxes import BoxError  # noqa: E402
from radt.envs import spec as env_spec  # noqa: E402
from radt.policy import PromptError, check_prompt  # noqa: E402

FIELDS = ("goal", "boxes", "box_mask", "z")
VALUES = (np.nan, np.inf, -np.inf, 1e30, -1e30, 1e308)
ZS = (0.5, 0.999, 1.5, -1, 2, 1e30, np.nan, 1 + 1j, 1 + 0j, "1", "0", None, True, False, [1], [[1]], 1.0, 0.0)


def _retype(a: np.ndarray, rng: np.random.Generator):
    """`a` in another container or dtype: what a careless caller might pass."""
    k = int(rng.integers(0, 10))
    if k == 0:
        return a.astype(np.complex128) + (1j if rng.random() < 0.5 else 0j)
    if k == 1:
        return np.full(a.shape, "2026-01-01", dtype="datetime64[D]")
    if k == 2:
        return a.astype("timedelta64[s]") if a.dtype.kind in "iu" else np.zeros(a.shape, "timedelta64[s]")
    if k == 3:
        o = a.astype(object)
        if o.size:
            o.flat[int(rng.integers(o.size))] = None
        return o
    if k == 4:
        return a.astype(str)
    if k == 5:  # a ragged nested list: one row shorter
        lst = a.tolist()
        if isinstance(lst, list) and lst and isinstance(lst[0], list) and lst[0]:
            lst[0] = lst[0][:-1]
        return lst
    if k == 6:
        return a.tolist()  # a plain nested list: fine
    if k == 7:
        return a.astype(np.float16 if a.dtype.kind == "f" else a.dtype)  # another real dtype: fine
    if k == 8:
        return a.reshape(-1)  # the wrong shape
    return a


def hostile_prompt(sp, rng: np.random.Generator) -> tuple[dict, str]:
    """One prompt (a dict of goal, boxes, box_mask, z) and a word for what was done to it."""
    B, N, d = int(rng.integers(1, 4)), int(rng.integers(0, 3)), sp.state_dim
    goal = rng.uniform(sp.state_low, sp.state_high, (B, d))
    c = rng.uniform(sp.state_low, sp.state_high, (B, N, d))
    w = rng.uniform(0, 0.3, (B, N, d)) * (sp.state_high - sp.state_low)
    p = {
        "goal": goal,
        "boxes": np.concatenate([c - w / 2, c + w / 2], -1),
        "box_mask": np.ones((B, N), bool),
        "z": int(rng.integers(0, 2)),
    }
    what = int(rng.integers(0, 4))
    field = FIELDS[int(rng.integers(0, 4))]
    if what == 0:
        return p, "intact"
    if field == "z":
        p["z"] = ZS[int(rng.integers(len(ZS)))] if what != 3 else rng.integers(0, 2, B + int(rng.integers(0, 2)))
        return p, f"z={p['z']!r}"
    if what == 1 and field != "box_mask":
        a = p[field]
        if a.size:
            a.flat[int(rng.integers(a.size))] = VALUES[int(rng.integers(len(VALUES)))]
        return p, f"{field} value"
    p[field] = _retype(p[field], rng)
    return p, f"{field} {type(p[field]).__name__} {getattr(p[field], 'dtype', '')}"


def judge(sp, p: dict) -> str:
    """accepted | refused | silent change: ... | raw error: ..."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # numpy's ComplexWarning is a silent change made loud
            goal, boxes, mask, z = check_prompt(sp, p["goal"], p["boxes"], p["box_mask"], p["z"])
    except (PromptError, BoxError) as e:
        name = str(e).split(":")[0].split("[")[0]
        return "refused" if name in FIELDS else f"raw error: unnamed field: {e}"
    except Exception as e:  # numpy's, or anything else that is not radt's own error
        return f"raw error: {type(e).__name__}: {e}"
    # accepted: each field must have been real numbers already, and come back as exactly those values
    try:
        given = {k: np.asarray(p[k]) for k in FIELDS}
    except ValueError as e:  # a ragged field was taken
        return f"silent change: a ragged field was accepted ({e})"
    for k, got in (("goal", goal), ("boxes", boxes), ("box_mask", mask), ("z", z)):
        g = given[k]
        if g.dtype.kind not in "biuf":
            return f"silent change: {k} of dtype {g.dtype} accepted"
        g = np.broadcast_to(g, got.shape)
        # goal and boxes: the float32 of what was given; box_mask and z: the very values (0.999 is not 1)
        want = g.astype(np.float32) if k in ("goal", "boxes") else g.astype(np.float64)
        if not np.array_equal(got.astype(want.dtype), want):
            return f"silent change: {k} {g!r} became {got!r}"
    return "accepted"


def run(n: int, seed: int = 0, envs=("fetch", "maze", "cardio")) -> dict:
    rng = np.random.default_rng(seed)
    counts: Counter = Counter()
    examples: dict[str, str] = {}
    for i in range(n):
        sp = env_spec(envs[i % len(envs)])
        p, what = hostile_prompt(sp, rng)
        verdict = judge(sp, p)
        kind = verdict.split(":")[0]
        counts[kind] += 1
        if kind not in ("accepted", "refused"):
            examples.setdefault(kind, f"{what}: {verdict}")
    return {
        "prompts": n,
        "seed": seed,
        **{k: counts.get(k, 0) for k in ("accepted", "refused", "silent change", "raw error")},
        "examples": examples,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    r = run(a.n, a.seed)
    print(json.dumps(r, indent=2))
    return 1 if r["silent change"] or r["raw error"] else 0


if __name__ == "__main__":
    sys.exit(main())
