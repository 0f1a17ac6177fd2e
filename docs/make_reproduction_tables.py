"""Print the paper's Tables 1-2 next to what the shipped checkpoints measured (their eval.json).

    .venv/bin/python docs/make_reproduction_tables.py > /tmp/tables.md

Paper numbers are transcribed from the paper's Table 1 (FetchReachObstacle, RADT column) and Table 2
(MazeObstacle, RADT column, MNC in units of 1e-2); ours come from radt/checkpoints/<env>/eval.json,
which scripts/ship_checkpoint.py wrote with `radt-lab eval ... --suite default`.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

PAPER_FETCH = {0.16: (0.049, 0.016, 0.989, 0.01), 0.18: (0.107, 0.018, 0.978, 0.009),
               0.20: (0.164, 0.027, 0.983, 0.017), 0.22: (0.247, 0.018, 0.989, 0.019),
               0.24: (0.409, 0.012, 1.0, 0.0)}
PAPER_MAZE = {1: (1.495, 0.096, 0.928, 0.022), 3: (4.455, 0.895, 0.868, 0.028), 4: (7.006, 1.156, 0.865, 0.02),
              5: (8.75, 0.531, 0.853, 0.015), 6: (10.38, 1.015, 0.843, 0.038), 7: (12.7, 1.0, 0.832, 0.038)}


def _ours(env: str) -> dict | None:
    f = ROOT / "radt" / "checkpoints" / env / "eval.json"
    return json.loads(f.read_text()) if f.exists() else None


def fetch_table() -> str:
    res = _ours("fetch")
    ours = {round(s["setting"]["box_width"], 2): s for s in res["settings"]} if res else {}
    lines = ["| box width | paper MNC | ours MNC | paper SR | ours SR |", "|---|---|---|---|---|"]
    for w, (m, ms, sr, srs) in PAPER_FETCH.items():
        o = ours.get(w)
        om = f"{o['mnc']:.3f} ± {o['mnc_std']:.3f}" if o else "-"
        osr = f"{o['success_rate']:.3f} ± {o['success_rate_std']:.3f}" if o else "-"
        lines.append(f"| {w:.2f}{'' if w == 0.16 else ' (zero-shot)'} | {m:.3f} ± {ms:.3f} | {om} | {sr:.3f} ± {srs:.3f} | {osr} |")
    return "\n".join(lines)


def maze_table() -> str:
    res = _ours("maze")
    ours = {s["setting"]["n_avoid"]: s for s in res["settings"]} if res else {}
    lines = ["| # avoid | paper MNC (1e-2) | ours MNC (1e-2) | paper SR | ours SR |", "|---|---|---|---|---|"]
    for n in sorted(set(PAPER_MAZE) | set(ours)):
        p = PAPER_MAZE.get(n)
        o = ours.get(n)
        pm = f"{p[0]:.3f} ± {p[1]:.3f}" if p else "-"
        psr = f"{p[2]:.3f} ± {p[3]:.3f}" if p else "-"
        om = f"{100 * o['mnc']:.3f} ± {100 * o['mnc_std']:.3f}" if o else "-"
        osr = f"{o['success_rate']:.3f} ± {o['success_rate_std']:.3f}" if o else "-"
        lines.append(f"| {n}{' (zero-shot)' if n > 1 else ''} | {pm} | {om} | {psr} | {osr} |")
    return "\n".join(lines)


def cardio_table() -> str:
    from radt.evaluate import markdown_table

    res = _ours("cardio")
    return markdown_table(res) if res else "(no shipped cardio evaluation)"


if __name__ == "__main__":
    print("## FetchReachObstacle (Table 1)\n\n" + fetch_table() + "\n")
    print("## MazeObstacle (Table 2)\n\n" + maze_table() + "\n")
    print("## CardiogenesisCellReprogramming (section 4.3)\n\n" + cardio_table() + "\n")
