"""Relabel samples (paper Alg. 2, contour sampler) as recordings: trajectories with their concave
and convex hulls, nooks, border points, sampled centroids and boxes.

    centroids, info = sampler.sample(states, lengths, n, rng, return_info=True)
    record_relabel_samples(info, "recordings/hulls.rrd", env="fetch", boxes=boxes)
"""

from __future__ import annotations

import numpy as np

from .events import RelabelSample


def relabel_samples(samples_info, env: str, boxes=None, z=None, box_dims: tuple = ()) -> list[RelabelSample]:
    """RelabelSample events from a sampler's `info` (its "hulls" list, or that list itself: one dict
    per trajectory with `points`, `concave`, `convex`, `nooks`, `border_points`, `centroids`).
    `boxes`: (E, N, 2 d_s) relabeled boxes per trajectory; `z`: (E,) or one int (default 1)."""
    rows = samples_info.get("hulls") if isinstance(samples_info, dict) else samples_info
    if rows is None:
        raise ValueError("relabel_samples: info has no 'hulls'; call sampler.sample(..., return_info=True) with the contour sampler")
    rows = list(rows)
    z = np.broadcast_to(np.asarray(1 if z is None else z, np.int64), (len(rows),))
    if boxes is not None and len(boxes) != len(rows):
        raise ValueError(f"relabel_samples: {len(boxes)} box sets for {len(rows)} trajectories; expected one per trajectory")
    out = []
    for i, h in enumerate(rows):
        missing = [k for k in ("points",) if k not in h]
        if missing:
            raise ValueError(f"relabel_samples: trajectory {i} info lacks {missing}; got keys {sorted(h)}")
        out.append(RelabelSample(
            sample=i, env=env, points=h["points"], concave=h.get("concave", ()), convex=h.get("convex", ()),
            nooks=h.get("nooks", ()), border_points=h.get("border_points"), centroids=h.get("centroids"),
            boxes=None if boxes is None else boxes[i], z=int(z[i]), box_dims=box_dims,
        ))
    return out


def record_relabel_samples(samples_info, path, env: str, boxes=None, z=None, box_dims: tuple = (),
                           sinks=("rrd",), run_info=None):
    """Write the samples to `path` (a prefix or .rrd/.mcap path); returns the files written."""
    from . import open_recorder

    rec = open_recorder(path, sinks=sinks, env=env, timeline="sample")
    with rec:
        if run_info is not None:
            rec.emit(run_info)
        for ev in relabel_samples(samples_info, env, boxes=boxes, z=z, box_dims=box_dims):
            rec.emit(ev)
    return rec.paths
