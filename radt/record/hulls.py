"""Relabel samples (paper Alg. 2) as recordings: trajectories with their concave and convex hulls
(contour sampler), nooks, border points, sampled centroids and boxes.

    ex = relabel_examples(ds, ds.spec, cfg.relabel, n=16)                            # radt.data.relabel
    record_relabel_samples(ex, ds.spec, cfg.relabel, "recordings/hulls.rrd", ds.meta)  # radt-lab dataset relabel-samples
    write_relabel_samples(info, "recordings/hulls.rrd", env="fetch", boxes=boxes)   # from a sampler's own info

`write_relabel_samples` takes what `sampler.sample(..., return_info=True)` returns; `record_relabel_samples`
what `relabel_examples` returns. The relabel always happens in radt.data, before: this module only draws.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .events import RelabelSample


def relabel_samples(
    samples_info, env: str, boxes=None, z=None, box_dims: tuple = (), sample_ids=None
) -> list[RelabelSample]:
    """RelabelSample events from a sampler's `info` (its "hulls" list, or that list itself: one dict
    per trajectory with `points`, `concave`, `convex`, `nooks`, `border_points`, `centroids`).
    `boxes`: (E, N, 2 d_s) relabeled boxes per trajectory (or a list of (N_i, 2 d_s)); `z`: (E,) or
    one int (default 1); `sample_ids`: (E,) numbers of the samples (default 0..E-1; the dataset rows)."""
    rows = samples_info.get("hulls") if isinstance(samples_info, dict) else samples_info
    if rows is None:
        raise ValueError(
            "relabel_samples: info has no 'hulls'; call sampler.sample(..., return_info=True) with the contour sampler"
        )
    rows = list(rows)
    z = np.broadcast_to(np.asarray(1 if z is None else z, np.int64), (len(rows),))
    if boxes is not None and len(boxes) != len(rows):
        raise ValueError(
            f"relabel_samples: {len(boxes)} box sets for {len(rows)} trajectories; expected one per trajectory"
        )
    ids = np.arange(len(rows)) if sample_ids is None else np.asarray(sample_ids, np.int64).reshape(-1)
    if len(ids) != len(rows):
        raise ValueError(
            f"relabel_samples: {len(ids)} sample_ids for {len(rows)} trajectories; expected one per trajectory"
        )
    out = []
    for i, h in enumerate(rows):
        missing = [k for k in ("points",) if k not in h]
        if missing:
            raise ValueError(f"relabel_samples: trajectory {i} info lacks {missing}; got keys {sorted(h)}")
        out.append(
            RelabelSample(
                sample=int(ids[i]),
                env=env,
                points=h["points"],
                concave=h.get("concave", ()),
                convex=h.get("convex", ()),
                nooks=h.get("nooks", ()),
                border_points=h.get("border_points"),
                centroids=h.get("centroids"),
                boxes=None if boxes is None else boxes[i],
                z=int(z[i]),
                box_dims=box_dims,
            )
        )
    return out


def write_relabel_samples(
    samples_info, path, env: str, boxes=None, z=None, box_dims: tuple = (), sinks=("rrd",), run_info=None
):
    """Write the samples of a sampler's `info` to `path` (a prefix or .rrd/.mcap path); returns the
    files written."""
    return _write(path, env, sinks, run_info, relabel_samples(samples_info, env, boxes=boxes, z=z, box_dims=box_dims))


def _write(path, env, sinks, run_info, events):
    from . import open_recorder

    rec = open_recorder(path, sinks=sinks, env=env, timeline="sample")
    with rec:
        if run_info is not None:
            rec.emit(run_info)
        for ev in events:
            rec.emit(ev)
    return rec.paths


def sinks_for(path) -> tuple[str, ...]:
    """The sinks a path asks for: .rrd -> Rerun, .mcap -> MCAP, no suffix -> both."""
    suffix = Path(path).suffix
    if suffix in ("", ".rrd", ".mcap"):
        return {".rrd": ("rrd",), ".mcap": ("mcap",)}.get(suffix, ("rrd", "mcap"))
    raise ValueError(f"{path}: recording suffix {suffix!r}; expected .rrd, .mcap or none (both)")


def example_samples(examples: dict, spec) -> list:
    """RelabelSample events of a pass-one relabel's examples (what `radt.data.relabel.relabel_examples`
    returns: each trajectory with its points, hulls and nooks (contour), centroids, real boxes and z).
    The relabel is the caller's: a recording draws what it is given and never calls the relabeler."""
    boxes = [b[m] for b, m in zip(examples["boxes"], examples["box_mask"])]  # padding slots repeat box 0
    # numbered by dataset row, so a sample can be found again in the dataset
    return relabel_samples(
        examples["info"],
        spec.name,
        boxes=boxes,
        z=examples["z"],
        box_dims=tuple(spec.box_dims),
        sample_ids=examples["traj"],
    )


def record_relabel_samples(examples: dict, spec, relabel_cfg, out, meta: dict | None = None, sinks=None):
    """Write the examples of a pass-one relabel (`relabel_examples(dataset, spec, relabel_cfg, n)`) with
    their hulls, nooks and boxes to `out` (sinks from its suffix), after a RunInfo naming the dataset
    (`meta`, its meta.json) and the relabel config; returns the files written."""
    from .events import RunInfo, as_jsonable

    events = example_samples(examples, spec)
    meta = {k: v for k, v in (meta or {}).items() if k != "shapes"}
    info = RunInfo.current(
        Path(out).stem,
        {
            "env": {"name": spec.name},
            "dataset": as_jsonable(meta),
            "relabel": as_jsonable(relabel_cfg),
            "samples": len(events),
        },
    )
    return _write(out, spec.name, sinks_for(out) if sinks is None else sinks, info, events)
