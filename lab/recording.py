"""A lab tab's session recording: each rollout the tab draws, as episodes of one .rrd/.mcap pair."""

from __future__ import annotations

from datetime import datetime
from pathlib import Path


class TabRecording:
    """Start and stop with the tab's Record toggle; `add(result)` records a published rollout. Each
    start gets a new file pair (toggles within one second are numbered, never overwritten)."""

    def __init__(self, env: str, box_dims, root, client_id: int):
        self.env, self.box_dims, self.root, self.client_id = env, tuple(box_dims), Path(root), client_id
        self.recorder = None
        self.episodes = 0

    @property
    def active(self) -> bool:
        return self.recorder is not None

    def _prefix(self) -> Path:
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        prefix = self.root / f"lab-{self.env}-{stamp}-c{self.client_id}"
        n = 1
        while prefix.with_suffix(".rrd").exists() or prefix.with_suffix(".mcap").exists():
            n += 1  # toggled again within the second: a new pair, never the last one overwritten
            prefix = prefix.with_name(f"lab-{self.env}-{stamp}-c{self.client_id}-{n}")
        return prefix

    def start(self, checkpoint) -> str:
        """Open a new pair; returns "" or why it could not (an unwritable folder is a message, not a crash)."""
        from radt import record

        if self.recorder is not None:
            return ""
        prefix = self._prefix()
        try:
            self.recorder = record.open_recorder(prefix, sinks=["rrd", "mcap"], env=self.env, run_name=prefix.name)
            self.recorder.emit(
                record.RunInfo.current(
                    prefix.name, {"env": self.env, "checkpoint": str(checkpoint), "source": "radt-lab serve"}
                )
            )
        except Exception as e:  # noqa: BLE001
            self.recorder = None
            return f"cannot record to {prefix}: {e}"
        self.episodes = 0
        return ""

    def add(self, res) -> None:
        """Each rollout of a published result as an episode: its prompt, trajectory and the newest
        step's attention (the tab keeps that one row over every key, for its first rollout)."""
        from radt import record

        if self.recorder is None:
            return
        for r in range(res.n):
            T = int(res.lengths[r])
            attention = (
                [(T - 1, res.last_attention, res.last_tokens)] if r == 0 and res.last_attention is not None else []
            )
            for ev in record.episode_events(
                self.episodes,
                self.env,
                res.goal_state,
                res.avoid_boxes,
                res.z,
                self.box_dims,
                res.states[r, : T + 1],
                res.actions[r, :T],
                res.costs[r, :T],
                res.inside[r, :T],
                res.success[r],
                res.body_poses if r == 0 else None,
                attention,
            ):
                self.recorder.emit(ev)
            self.episodes += 1
        self.recorder.flush()

    def stop(self) -> None:
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
