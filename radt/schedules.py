"""Learning-rate schedules of the paper (appendix B.2, Table 4), written here as pure functions of the step.

- "lambdalr": MGPO's LambdaLR, a linear warmup to the peak, then constant: lr * min((step+1)/warmup, 1).
- "cosine_warm_restarts": the CosineAnnealingWarmupRestarts the paper used (Katsura 2021, not on the
  package index): cycles of `T_0` steps (each `T_mult` times longer than the last); every cycle warms up
  linearly from `min_lr` to the peak over `warmup_steps`, then follows a half cosine back to `min_lr`.

Pure functions keep resume exact: the lr at step n depends on n alone, never on scheduler state.
"""

from __future__ import annotations

import math


def lr_at(
    step: int, *, scheduler: str, lr: float, warmup_steps: int, T_0: int = 1000, T_mult: int = 1, min_lr: float = 0.0
) -> float:
    if scheduler == "lambdalr":
        return lr * min((step + 1) / max(warmup_steps, 1), 1.0)
    if scheduler == "cosine_warm_restarts":
        cycle_len, t = T_0, step
        while t >= cycle_len:  # find the position inside the current cycle
            t -= cycle_len
            cycle_len = cycle_len * T_mult
        warm = min(warmup_steps, cycle_len - 1)
        if t < warm:
            return min_lr + (lr - min_lr) * t / warm
        frac = (t - warm) / max(cycle_len - warm, 1)
        return min_lr + (lr - min_lr) * (1 + math.cos(math.pi * frac)) / 2
    raise ValueError(f"unknown scheduler {scheduler!r}; expected lambdalr or cosine_warm_restarts")
