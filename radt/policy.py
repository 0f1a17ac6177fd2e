"""A trained RADT as a greedy policy over a batch of episodes, and the checkpoint file format.

    policy = Policy.from_checkpoint("runs/fetch-small/model.pt", expect_env="fetch")
    policy.reset(goal, boxes, box_mask, z=1)       # numpy: (B, d_s), (B, N, 2 d_s), (B, N)
    while ...:
        actions = policy.act(states)               # (B, d_a) float32 in [-1, 1], or (B,) int64

`act` feeds the model only the new tokens (KV cache), keeps the timestep counter and feeds the
previous action itself. The checkpoint format is defined once here (`checkpoint_dict`): the trainer
writes what it returns and `from_checkpoint` reads it.
"""

from __future__ import annotations

import dataclasses
import pickle
import re
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf.errors import OmegaConfBaseException

from radt import boxes as boxlib
from radt.config import ConfigError, from_dict, to_dict
from radt.envs import ReachAvoidSpec
from radt.envs import spec as env_spec
from radt.model import RADT

CHECKPOINT_FORMAT = "radt-checkpoint"
CHECKPOINT_VERSION = 1
CHECKPOINT_KEYS = ("format", "version", "env", "config", "step", "model", "metrics")


class CheckpointError(ValueError):
    """A file that is not a readable radt checkpoint (or not one for the expected environment)."""


def _plain(x: Any) -> Any:
    """Numpy scalars/arrays and tuples -> plain Python, so the file loads with weights_only=True."""
    if isinstance(x, dict):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if x is None or isinstance(x, (bool, int, float, str, torch.Tensor)):
        return x
    raise TypeError(f"checkpoint: {type(x).__name__} value {x!r} is not plain data (dict, list, number, str, tensor)")


def checkpoint_dict(model: RADT, cfg_dict, env_name: str, step: int, metrics: dict | None = None) -> dict:
    """The checkpoint file's content: tensors and plain data only (see docs/CONTRACTS.md)."""
    if dataclasses.is_dataclass(cfg_dict):
        cfg_dict = to_dict(cfg_dict)
    return {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "env": env_spec(env_name).name,
        "config": _plain(cfg_dict),
        "step": int(step),
        "model": {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
        "metrics": _plain(dict(metrics or {})),
    }


def read_checkpoint(path: Path) -> dict:
    """A radt checkpoint file as its dict (format, version and keys checked), or a CheckpointError
    saying what is wrong with it: Policy.from_checkpoint, train.init_from and the tables read it so."""
    return read_checkpoint_file(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, CHECKPOINT_KEYS, "radt", "radt-lab train")


def read_checkpoint_file(
    path, fmt: str, version: int, keys=(), what: str = "radt", writer: str = "radt-lab train"
) -> dict:
    """A checkpoint file of format `fmt` and `version` (RADT's, the baselines') as its dict, or a
    CheckpointError that says what is wrong with it: missing, a broken or foreign pickle, another
    format or version, lacking one of `keys`. `what` and `writer` name the kind in the messages."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist (expected a .pt file written by {writer})")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        # weights_only refuses a pickled class by name; anything else is a broken pickle stream
        found = re.search(r"Unsupported global: GLOBAL (\S+)", str(e))
        if found:
            raise CheckpointError(
                f"{path}: not a {what} checkpoint: it holds objects other than tensors and plain data "
                f"(a {found.group(1)}), which torch.load(weights_only=True) refuses"
            ) from None
        raise CheckpointError(
            f"{path}: could not be read as a checkpoint; the file may be truncated or corrupt"
        ) from None
    except Exception as e:  # truncated zip archive, ...
        why = str(e).splitlines()[0] if str(e) else ""
        raise CheckpointError(
            f"{path}: could not be read as a checkpoint ({type(e).__name__}: {why}); "
            "the file may be truncated or corrupt"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != fmt:
        got = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(f"{path}: not a {what} checkpoint (expected 'format': {fmt!r}, got {got!r})")
    if ckpt.get("version") != version:
        raise CheckpointError(
            f"{path}: {what} checkpoint version {ckpt.get('version')!r}; this radt reads version {version}"
        )
    missing = [k for k in keys if k not in ckpt]
    if missing:
        raise CheckpointError(f"{path}: checkpoint lacks {missing}")
    return ckpt


# How far outside the env's declared state bounds a prompt's goal or box bound may lie, in multiples
# of the bounds' span per dimension: generous (a box may hang over the edge of the workspace), but a
# value far beyond anything the model was normalised on gives meaningless or non-finite actions.
PROMPT_RANGE = 1.0


class PromptError(ValueError):
    """A prompt (goal, avoid boxes, z) the policy cannot be given; the message names the field."""


def real_array(x, name: str, expected: str) -> np.ndarray:
    """`x` as an array of real numbers (bool, integer or float dtype) without changing a value, or a
    PromptError naming the field: a ragged nested list (numpy's "setting an array element with a
    sequence"), complex numbers (a cast would drop the imaginary part), datetimes, strings (a cast
    would parse "1.0"), objects or None."""
    try:
        a = np.asarray(x)
    except (ValueError, TypeError):  # rows of different lengths, or an object numpy cannot stack
        raise PromptError(
            f"{name}: expected {expected} of numbers, got a ragged or irregular nesting "
            f"(rows of different lengths?): {_short(x)}"
        ) from None
    if a.dtype.kind not in "biuf":
        kind = {
            "c": "complex",
            "M": "datetime",
            "m": "timedelta",
            "U": "string",
            "S": "bytes",
            "O": "object",
            "V": "structured",
        }.get(a.dtype.kind, str(a.dtype))
        raise PromptError(
            f"{name}: expected {expected} of real numbers, got {kind} values (dtype {a.dtype}): {_short(x)}"
        )
    return a


def _short(x, limit: int = 80) -> str:
    text = repr(x)
    return text if len(text) <= limit else text[:limit] + "..."


def check_z(z, B: int) -> np.ndarray:
    """z as (B,) int64, checked before any cast: exactly 0 or 1 (0.5, 0.999, 1.5, True-as-string, 1+1j
    refused, not rounded), one for all episodes or one per episode; a PromptError naming it."""
    zf = real_array(z, "z", "0 or 1, one or one per episode,")
    try:
        zf = np.broadcast_to(zf, (B,))
    except ValueError:
        raise PromptError(
            f"z: the avoid success indicator must be 0 or 1 (one, or one per episode: {B}), got shape {zf.shape}"
        ) from None
    ok = (zf == 0) | (zf == 1)
    if not ok.all():
        bad = zf[~ok][0]
        raise PromptError(f"z: the avoid success indicator must be 0 or 1, got {bad:g}")
    return zf.astype(np.int64)


def check_prompt(spec: ReachAvoidSpec, goal, boxes=None, box_mask=None, z=1):
    """The one check of a prompt, for every entry point (Policy.reset, so evaluate.rollout and the lab).

    goal (B, d_s); boxes (B, N, 2 d_s) or None; box_mask (B, N) or None; z 0/1 or (B,) of them.
    Values must be finite and within PROMPT_RANGE spans of the state bounds; a box's lower bounds
    <= its upper ones; z exactly 0 or 1 (0.5 is not "0"). Returns them as float32 / bool / int64
    arrays; raises PromptError naming the field and the value."""
    d = spec.state_dim
    span = (spec.state_high - spec.state_low).astype(np.float64)
    lo_ok, hi_ok = spec.state_low - PROMPT_RANGE * span, spec.state_high + PROMPT_RANGE * span

    def in_range(x: np.ndarray, name: str) -> None:
        if not np.isfinite(x).all():
            raise PromptError(f"{name}: every value must be finite, got {x[~np.isfinite(x)].flat[0]}")
        reps = x.shape[-1] // d  # a box holds two corners
        bad = (x < np.tile(lo_ok, reps)) | (x > np.tile(hi_ok, reps))
        if bad.any():
            idx = tuple(int(i) for i in np.argwhere(bad)[0])
            j = idx[-1] % d
            raise PromptError(
                f"{name}{list(idx)} = {x[idx]:g}: outside [{lo_ok[j]:g}, {hi_ok[j]:g}], the state "
                f"bounds of dimension {j} widened by {PROMPT_RANGE:g} span(s)"
            )

    goal = real_array(goal, "goal", f"an array of shape (B, {d})").astype(np.float64)
    if goal.ndim != 2 or goal.shape[1] != d:
        raise PromptError(f"goal: expected shape (B, {d}) (use goal[None] for one episode), got {goal.shape}")
    B = goal.shape[0]
    in_range(goal, "goal")
    boxes = (
        np.zeros((B, 0, 2 * d))
        if boxes is None
        else real_array(boxes, "boxes", f"an array of shape ({B}, N, {2 * d})").astype(np.float64)
    )
    if boxes.ndim != 3 or boxes.shape[0] != B or boxes.shape[2] != 2 * d:
        raise PromptError(f"boxes: expected shape ({B}, N, {2 * d}), got {boxes.shape}")
    N = boxes.shape[1]
    box_mask = (
        np.ones((B, N), bool)
        if box_mask is None
        else real_array(box_mask, "box_mask", f"a bool array of shape ({B}, {N})")
    )
    if box_mask.shape != (B, N) or box_mask.dtype != bool:
        raise PromptError(f"box_mask: expected a bool array of shape ({B}, {N}), got {box_mask.dtype} {box_mask.shape}")
    for i in range(B):
        real = boxes[i][box_mask[i]].reshape(-1, 2 * d)
        in_range(real, f"boxes[{i}]")
        boxlib.validate(real, d, name=f"boxes[{i}]")  # lower <= upper: a BoxError (a ValueError) naming the bound
    return goal.astype(np.float32), boxes.astype(np.float32), box_mask, check_z(z, B)


class Policy:
    """Greedy actions (tanh mean, or argmax) for B episodes at once, with the KV cache."""

    def __init__(self, model: RADT, spec: ReachAvoidSpec, config: dict | Any):
        if (model.state_dim, model.action_dim, model.discrete) != (spec.state_dim, spec.action_dim, spec.discrete):
            raise ValueError(
                f"Policy: the model (state_dim={model.state_dim}, action_dim={model.action_dim}, "
                f"discrete={model.discrete}) does not fit env {spec.name!r} (state_dim={spec.state_dim}, "
                f"action_dim={spec.action_dim}, discrete={spec.discrete})"
            )
        self.model = model.eval()
        self.spec = spec
        self.config = to_dict(config) if dataclasses.is_dataclass(config) else dict(config)
        self.step: int | None = None  # training step of the checkpoint, when loaded from one
        self.metrics: dict = {}
        self.last_k: np.ndarray | None = None  # (B,) avoid-awareness probability of the last act
        self._cache = None
        self._contrast = None  # with z_guidance: the same episodes decoded with z flipped
        self._has_box: torch.Tensor | None = None  # (B,) the episodes guidance acts on
        self._t = 0
        self._prev_action: torch.Tensor | None = None
        self.z_guidance = float(model.cfg.z_guidance)  # a decoding choice, model.z_guidance; may be changed
        self.action_gain = float(model.cfg.action_gain)  # a decoding choice, model.action_gain; may be changed
        if spec.discrete and self.action_gain != 1.0:
            raise ValueError(
                f"model.action_gain={self.action_gain:g} scales continuous actions; env {spec.name!r} has "
                "discrete ones (leave it at 1)"
            )

    @classmethod
    def from_checkpoint(cls, path, device: str | torch.device = "cpu", expect_env: str | None = None) -> "Policy":
        """Rebuild the model from the file alone (its config, env and weights)."""
        path = Path(path)
        ckpt = read_checkpoint(path)
        try:
            sp = env_spec(str(ckpt["env"]))
        except ValueError as e:
            raise CheckpointError(f"{path}: {e}") from None
        if expect_env is not None and env_spec(expect_env).name != sp.name:
            raise CheckpointError(
                f"{path} is a checkpoint for env {sp.name!r}, expected one for {env_spec(expect_env).name!r}"
            )
        try:
            cfg = from_dict(ckpt["config"])
        except (ConfigError, ValueError, OmegaConfBaseException) as e:  # from_dict lets OmegaConf's errors through
            raise CheckpointError(
                f"{path}: its stored config does not fit this radt: {str(e).splitlines()[0]}"
            ) from None
        max_len = min(sp.max_episode_steps, cfg.model.max_timestep)
        model = RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=max_len, box_dims=sp.box_dims)
        try:
            model.load_state_dict(ckpt["model"])
        except RuntimeError as e:
            raise CheckpointError(
                f"{path}: the weights do not fit the model its config describes: {str(e).splitlines()[0]}"
            ) from None
        policy = cls(model.to(device), sp, ckpt["config"])
        policy.step = int(ckpt["step"])
        policy.metrics = dict(ckpt["metrics"])
        return policy

    @property
    def device(self) -> torch.device:
        return self.model.state_mean.device

    @property
    def adelta(self) -> float:
        return self.model.adelta

    @adelta.setter
    def adelta(self, value: float) -> None:
        """Takes effect from the next token; reset() for a rollout equal to a fresh one at this value."""
        self.model.adelta = value

    @property
    def batch_size(self) -> int | None:
        return None if self._cache is None else self._cache.batch_size

    def reset(self, goal, boxes=None, box_mask=None, z=1) -> None:
        """Start B episodes with prompt (z, boxes, goal): goal (B, d_s); boxes (B, N, 2 d_s) or None
        for no avoid box; box_mask (B, N) bool (None: all real); z an int or (B,) of 0/1."""
        goal, boxes, box_mask, z = check_prompt(self.spec, goal, boxes, box_mask, z)
        t = lambda x: torch.tensor(x, device=self.device)  # noqa: E731  (a copy: inputs may be read-only views)
        self._cache = self.model.start(t(goal), t(boxes), t(box_mask), t(z))
        self._contrast = self.model.start(t(goal), t(boxes), t(box_mask), 1 - t(z)) if self.z_guidance else None
        self._has_box = t(box_mask).any(dim=-1)
        self._t = 0
        self._prev_action = None

    def retarget(self, goal) -> None:
        """Give the B running episodes new goals (B, d_s), boxes and z unchanged, keeping their context:
        the prompt's keys and values are recomputed for the new goals (prompt tokens attend only to the
        prompt, so this is what a fresh start would hold there) and later state tokens read the new goal
        (model.goal_relative); the states and actions so far stay as they were fed. reset() instead
        would have every episode act as on its first step."""
        if self._cache is None:
            raise RuntimeError("Policy.retarget before Policy.reset: call reset(goal, boxes, ...) to start episodes")
        goal = check_prompt(self.spec, goal)[0]  # the boxes and z were checked at reset
        if goal.shape[0] != self._cache.batch_size:
            raise PromptError(
                f"goal: expected {self._cache.batch_size} rows, one per running episode, got {goal.shape[0]}"
            )
        with torch.inference_mode():  # the caches hold inference tensors (RADT.start / step)
            for cache in (self._cache, self._contrast):
                if cache is None:
                    continue
                fresh = self.model.start(torch.tensor(goal, device=self.device), cache.boxes, cache.box_mask, cache.z)
                P = cache.n_prompt
                for store, new in ((cache.keys, fresh.keys), (cache.values, fresh.values)):
                    for layer, buf in enumerate(store):
                        buf[:, :, :P] = new[layer][:, :, :P]
                cache.goal = fresh.goal

    def _guided(self, out: dict, flipped: dict) -> dict:
        """z-guidance (model.z_guidance): x + w (x - x with z flipped), on the logits, the bins' logits
        or the action, for the episodes with an avoid box (without one, z names nothing to avoid)."""
        w = self.z_guidance * self._has_box.to(torch.float32)
        key = "logits" if self.spec.discrete else "action_logits" if "action_logits" in out else "action"
        x, x0 = out[key].float(), flipped[key].float()
        guided = x + w.view(-1, *[1] * (x.dim() - 1)) * (x - x0)
        out = dict(out)
        if key == "action_logits":
            out["action"] = self.model.bin_action(guided)
        out[key] = guided
        return out

    def act(self, states, return_attention: bool = False):
        """states (B, d_s) -> greedy actions: (B, d_a) float32 in [-1, 1], or (B,) int64.

        With return_attention also {"attention": (L, B, H, K) float32 of the state token over all
        tokens so far, "tokens": K labels, "k": (B,) avoid-awareness probabilities}.
        """
        if self._cache is None:
            raise RuntimeError("Policy.act before Policy.reset: call reset(goal, boxes, ...) to start episodes")
        B = self._cache.batch_size
        states = np.asarray(states, dtype=np.float32)
        if states.shape != (B, self.spec.state_dim):
            raise ValueError(f"states: expected shape ({B}, {self.spec.state_dim}) as at reset, got {states.shape}")
        if not np.isfinite(states).all():
            raise ValueError(f"states: every value must be finite, got {states[~np.isfinite(states)][0]}")
        s = torch.tensor(states, device=self.device)
        timestep = torch.full((B,), self._t, dtype=torch.long, device=self.device)
        out = self.model.step(self._cache, s, timestep, self._prev_action, return_attention=return_attention)
        if self._contrast is not None:
            out = self._guided(out, self.model.step(self._contrast, s, timestep, self._prev_action))
        if self.spec.discrete:
            a = out["logits"].argmax(dim=-1)  # (B,) int64
        else:
            # tanh already; the clip guards the env's bounds (guidance and the gain can leave them)
            a = (out["action"].float() * self.action_gain).clamp(-1.0, 1.0)
        if not self.spec.discrete and not torch.isfinite(a).all():
            # never hand a NaN to an env (MuJoCo takes it and warns of "Nan, Inf or huge value in CTRL")
            raise RuntimeError("Policy.act: the model returned non-finite actions for these states and prompt")
        self._prev_action = a
        self._t += 1
        self.last_k = out["k"].float().cpu().numpy()
        actions = a.cpu().numpy()
        if not return_attention:
            return actions
        info = {"attention": out["attention"].float().cpu().numpy(), "tokens": out["tokens"], "k": self.last_k}
        return actions, info
