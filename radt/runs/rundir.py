"""One run folder: every file name in it, and the one rule for which evaluation stands for the run.

    recordings/fetch-small-s0-20261214-031502-3fa2/
      config.yaml          the resolved config (every default filled in)
      run.json             name, env, preset, seed, git revision, package versions, created (sweep, trial)
      status.json          state (running | finished | crashed | interrupted | stopped), pid, heartbeat,
                           step, wall time
      writer.lock          held (flock) by the one process writing the run: its pid and host inside
      metrics.jsonl        one JSON object a line: {"kind": "train", "step", "loss", ...} and
                           {"kind": "eval", "step", "mnc", "success_rate", ...} per checkpoint
      checkpoints/step-000500.pt ...   model checkpoints (radt.policy format)
      trainer.pt           the latest trainer state (optimiser, RNG, data order) for --resume
      chosen.json          the checkpoint the selection rule picked, with its metrics
      model.pt             a copy of the chosen checkpoint, once the run finished
      eval/                `radt-lab eval` results for this run (SUITE-CHECKPOINT[-PROMPT].json and .md)
      tags.json            the user's tags and note
      *.rrd, *.mcap        recordings

Code outside radt/runs names these files through a RunDir (`RunDir(path).metrics`), so a file is
renamed in one place.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Iterator

RECORDING_SUFFIXES = (".rrd", ".mcap")


class RunError(ValueError):
    """A path or name that is not a run directory, or runs that cannot be compared."""


def read_json(path: str | Path) -> dict[str, Any] | None:
    try:
        return json.loads(Path(path).read_text())
    except (FileNotFoundError, NotADirectoryError, json.JSONDecodeError):
        return None


def iter_metrics(path: str | Path) -> Iterator[dict[str, Any]]:
    if not Path(path).exists():
        return
    for line in Path(path).read_text().splitlines():
        try:
            yield json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by a crash


def own_file(p: Path, root: Path) -> bool:
    """A regular file (no symlink) that lies inside `root` once resolved: what the lab may open for a
    web client, whatever links someone left in a run folder."""
    return p.is_file() and not p.is_symlink() and p.resolve().is_relative_to(Path(root).resolve())


class RunDir:
    """A run folder by its files. Paths are attributes (`rd.config`, `rd.metrics`, `rd.eval_dir`, ...);
    the read_* methods return plain data and never raise for a missing or torn file (None or empty)."""

    CONFIG, INFO, STATUS, LOCK = "config.yaml", "run.json", "status.json", "writer.lock"
    METRICS, CHECKPOINTS, TRAINER, CHOSEN = "metrics.jsonl", "checkpoints", "trainer.pt", "chosen.json"
    MODEL, EVAL, TAGS = "model.pt", "eval", "tags.json"

    def __init__(self, path: str | Path):
        self.path = Path(path)
        p = self.path
        self.config, self.info, self.status, self.lock = p / self.CONFIG, p / self.INFO, p / self.STATUS, p / self.LOCK
        self.metrics, self.checkpoints, self.trainer = p / self.METRICS, p / self.CHECKPOINTS, p / self.TRAINER
        self.chosen, self.model, self.eval_dir, self.tags = (
            p / self.CHOSEN,
            p / self.MODEL,
            p / self.EVAL,
            p / self.TAGS,
        )

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    @staticmethod
    def checkpoint_name(step: int) -> str:
        """The checkpoint of `step`, relative to the run folder (as metrics and chosen.json name it)."""
        return f"{RunDir.CHECKPOINTS}/step-{int(step):06d}.pt"

    @staticmethod
    def of_checkpoint(ckpt: str | Path) -> "RunDir | None":
        """The run a checkpoint file belongs to (RUN/checkpoints/step-N.pt or RUN/model.pt), if it is one."""
        ckpt = Path(ckpt)
        run = ckpt.parent.parent if ckpt.parent.name == RunDir.CHECKPOINTS else ckpt.parent
        return RunDir(run) if (run / RunDir.INFO).exists() else None

    def is_run(self) -> bool:
        """A run directory is one that `runs.create` made: it has run.json (or at least config.yaml)."""
        return self.path.is_dir() and (self.info.exists() or self.config.exists())

    # -- reading ---------------------------------------------------------------------------------

    def read_info(self) -> dict[str, Any]:
        return read_json(self.info) or {}

    def read_status(self) -> dict[str, Any]:
        return read_json(self.status) or {}

    def read_chosen(self) -> dict[str, Any] | None:
        """chosen.json, else the copy a finished status keeps."""
        return read_json(self.chosen) or self.read_status().get("chosen") or None

    def read_marks(self) -> dict[str, Any]:
        m = read_json(self.tags) or {}
        return {"tags": list(m.get("tags", [])), "note": m.get("note", "")}

    def read_config(self) -> dict[str, Any]:
        """config.yaml as nested plain data; RunError if the run has none."""
        from omegaconf import OmegaConf

        if not self.config.exists():
            raise RunError(f"{self.path}: no config.yaml, so its settings are unknown")
        return OmegaConf.to_container(OmegaConf.load(self.config))

    def read_metrics(self, kind: str | None = None) -> Iterator[dict[str, Any]]:
        for rec in iter_metrics(self.metrics):
            if isinstance(rec, dict) and (kind is None or rec.get("kind") == kind):
                yield rec

    def last_metric(self, kind: str, tail_bytes: int = 65536) -> dict[str, Any] | None:
        """The last metrics line of `kind`, read from the file's end so a long run costs no full read
        (the Runs panel polls this while runs train)."""
        if not self.metrics.exists():
            return None
        with open(self.metrics, "rb") as f:
            f.seek(0, 2)
            f.seek(max(0, f.tell() - tail_bytes))
            lines = f.read().decode("utf-8", "replace").splitlines()
        for line in reversed(lines):
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue  # a line cut by a crash, or the first, partial line of the tail
            if isinstance(rec, dict) and rec.get("kind") == kind:
                return rec
        return None

    def checkpoint_files(self) -> list[tuple[int, Path]]:
        """(step, file) of every checkpoint, oldest first; regular files inside the run only (own_file):
        the lab loads what this lists."""
        out = []
        for f in sorted(self.checkpoints.glob("step-*.pt")):
            if not own_file(f, self.path):
                continue  # a link out of the run (or a checkpoints/ folder that is one): not this run's
            try:
                out.append((int(f.stem.split("-", 1)[1]), f))
            except ValueError:
                continue
        return out

    def recording_files(self) -> list[Path]:
        return sorted(p for p in self.path.rglob("*") if p.suffix in RECORDING_SUFFIXES and own_file(p, self.path))

    # -- which evaluation stands for the run ----------------------------------------------------------

    def is_chosen_model(self, result: dict[str, Any], chosen: dict[str, Any] | None = None) -> bool:
        """Whether an evaluation result is of the chosen model: model.pt or the chosen checkpoint, at the
        chosen step where both name a step (an older model.pt's evaluation is not)."""
        if chosen is None:
            chosen = self.read_chosen() or {}
        stem = Path(str(result.get("checkpoint", ""))).stem
        if stem not in {Path(self.MODEL).stem, Path(str(chosen.get("checkpoint", ""))).stem}:
            return False
        return result.get("step") is None or chosen.get("step") is None or int(result["step"]) == int(chosen["step"])

    def evaluations(self) -> dict[tuple[str, str], dict[str, Any]]:
        """{(suite, prompt): result} of the `radt-lab eval` results in eval/, the one rule for which
        evaluation stands for a run: per suite and prompt (task, or an ablation such as no-avoid, each its
        own entry), the chosen model's result if there is one, else the latest checkpoint's; of equals,
        the one over the most evaluation seeds, then episodes, then the newest file. A result without a
        prompt (older files) is the task's. Each result carries its "file" and "chosen" (is_chosen_model)."""
        chosen = self.read_chosen() or {}
        best: dict[tuple[str, str], tuple[tuple, dict]] = {}
        for f in sorted(self.eval_dir.glob("*.json")):
            res = read_json(f)
            if not isinstance(res, dict) or "suite" not in res:
                continue
            res["file"], res["chosen"] = str(f), self.is_chosen_model(res, chosen)
            key = (str(res["suite"]), str(res.get("prompt") or "task"))
            episodes = res.get("episodes") if isinstance(res.get("episodes"), int) else 0
            rank = (res["chosen"], res.get("step") or -1, len(res.get("seeds") or [0]), episodes, f.stat().st_mtime)
            if key not in best or rank > best[key][0]:
                best[key] = (rank, res)
        return {k: r for k, (_, r) in sorted(best.items(), key=lambda kv: eval_order(kv[0]))}


def eval_order(key: tuple[str, str]) -> tuple:
    """Suites by name; in each, the task result first, then its ablations."""
    suite, prompt = key
    return suite, prompt != "task", prompt


def eval_label(suite: str, prompt: str) -> str:
    """How a table names one evaluation: `suite in_dist, prompt task` / `..., prompt no-avoid (ablation)`."""
    return f"suite {suite}, prompt {prompt}" + ("" if prompt == "task" else " (ablation)")
