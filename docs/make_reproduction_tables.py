"""Print the paper's Tables 1-2 next to what the shipped checkpoints measured (their eval.json).

    .venv/bin/python docs/make_reproduction_tables.py > /tmp/tables.md

Paper numbers: the RADT columns of Table 1 (FetchReachObstacle) and Table 2 (MazeObstacle, MNC in
units of 1e-2), from the env entries' transcription of both tables (radt/envs/fetch.py, maze.py); ours come from
radt/checkpoints/<env>/eval.json, which scripts/ship_checkpoint.py wrote with `radt-lab eval ... --suite
default`. `radt-lab table fetch-widths|maze-counts` prints all four methods with our baseline runs.
"""

from __future__ import annotations

import json
from pathlib import Path

from radt.envs import entry as env_entry

ROOT = Path(__file__).resolve().parents[1]

# one transcription of the paper's tables, shared with `radt-lab table` (radt/tables.py reads it): the RADT column
PAPER_FETCH = env_entry("fetch").paper_table.results["radt"]
PAPER_MAZE = env_entry("maze").paper_table.results["radt"]


def _ours(env: str) -> dict | None:
    f = ROOT / "radt" / "checkpoints" / env / "eval.json"
    return json.loads(f.read_text()) if f.exists() else None


def _pm(mean: float, std: float) -> str:
    return f"{mean:.3f} ± {std:.3f}"


def _measured(setting: dict | None, mnc_scale: float = 1) -> tuple[str, str]:
    """A setting of our eval.json as (MNC, SR) cells, '-' where it was not measured."""
    if setting is None:
        return "-", "-"
    return (
        _pm(mnc_scale * setting["mnc"], mnc_scale * setting["mnc_std"]),
        _pm(setting["success_rate"], setting["success_rate_std"]),
    )


def fetch_table() -> str:
    res = _ours("fetch")
    ours = {round(s["setting"]["box_width"], 2): s for s in res["settings"]} if res else {}
    lines = ["| box width | paper MNC | ours MNC | paper SR | ours SR |", "|---|---|---|---|---|"]
    for w, (m, ms, sr, srs) in PAPER_FETCH.items():
        o = ours.get(w)
        om, osr = _measured(o)
        lines.append(f"| {w:.2f}{'' if w == 0.16 else ' (zero-shot)'} | {_pm(m, ms)} | {om} | {_pm(sr, srs)} | {osr} |")
    return "\n".join(lines)


def maze_table() -> str:
    res = _ours("maze")
    ours = {s["setting"]["n_avoid"]: s for s in res["settings"]} if res else {}
    lines = ["| # avoid | paper MNC (1e-2) | ours MNC (1e-2) | paper SR | ours SR |", "|---|---|---|---|---|"]
    for n in sorted(set(PAPER_MAZE) | set(ours)):
        p = PAPER_MAZE.get(n)
        pm, psr = (_pm(p[0], p[1]), _pm(p[2], p[3])) if p else ("-", "-")
        om, osr = _measured(ours.get(n), mnc_scale=100)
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
