"""Structured configs: one dataclass per section, paper defaults, YAML on top, `key=value` overrides.

    cfg = load("configs/fetch.yaml", ["train.steps=2000", "model.adelta=1"])

An unknown key is an error (OmegaConf struct mode), never a silent no-op. `to_dict(cfg)` gives the
resolved config as plain data, which is what a run directory and a checkpoint store.
"""

from __future__ import annotations

import dataclasses
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException


def env_names() -> tuple[str, ...]:
    """The registered environments (radt.envs.names()), read when asked: an env registered after this
    module loaded (a test's) is a valid env.name too."""
    from radt.envs import names

    return names()


def _entry(name: str):
    from radt.envs import entry

    return entry(name)


def _default_env() -> str:
    from radt.envs import DEFAULT_ENV

    return DEFAULT_ENV


def __getattr__(name: str):
    if name == "ENV_NAMES":  # kept for callers: `from radt.config import ENV_NAMES` reads the registry now
        return env_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# the paper's avoid-centroid samplers (radt/data/samplers.py); `path` is ours (radt/data/on_path.py)
PAPER_SAMPLERS = ("uniform", "limited", "contour")
PROMPT_SAMPLERS = PAPER_SAMPLERS + ("path",)


def _finite_nonneg(v, name: str) -> None:
    if not (isinstance(v, (int, float)) and v >= 0 and v < float("inf")):
        raise ConfigError(f"{name}: must be finite and >= 0, got {v!r}")


def _finite(
    v, name: str, above: float | None = None, at_least: float | None = None, below: float | None = None
) -> None:
    """A finite number (NaN is refused: it compares False with every bound) in the range given."""
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
    ok = ok and (above is None or v > above) and (at_least is None or v >= at_least) and (below is None or v < below)
    if not ok:
        want = " and ".join(f"{op} {b:g}" for op, b in ((">", above), (">=", at_least), ("<", below)) if b is not None)
        raise ConfigError(f"{name}: {v!r}; expected a finite number" + (f" {want}" if want else ""))


def _int_at_least(v, name: str, low: int) -> None:
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ConfigError(f"{name}: {v!r}; expected an integer >= {low}")


def check_run_name(name) -> None:
    """run.name is one folder directly under run.root (empty: a name is made): no path separators, not
    '.' or '..', not hidden, so no run name writes outside the recordings root."""
    if name == "":
        return
    bad = (
        not isinstance(name, str)
        or "/" in name
        or "\\" in name
        or "\0" in name
        or name.startswith(".")
        or name != name.strip()
        or len(name) > 200
        or any(ord(c) < 32 for c in name)
    )
    if bad:
        raise ConfigError(
            f"run.name={name!r}: expected one folder name under run.root (letters, digits, '-', '_'; "
            "no '/', no leading '.', at most 200 characters), e.g. run.name=maze-lr3e-4"
        )


def _one_of(v, name: str, options) -> None:
    if v not in options:
        raise ConfigError(f"{name}: {v!r}; expected one of {', '.join(map(str, options))}")


class ConfigError(ValueError):
    """A config file or override that does not fit the schema."""


@dataclass
class EnvConfig:
    name: str = field(default_factory=_default_env)  # one of radt.envs.names(); radt.envs.DEFAULT_ENV
    box_width: float = 0.16  # fetch: width of the avoid cube at evaluation (paper 4.1)
    n_avoid: int = 1  # maze: number of circular avoid regions
    goal: str = "fhf_bmp2"  # cardio: goal by name (fhf | fhf_bmp2) or a 15-character bit string
    # fetch, maze: solid obstacles the agent cannot enter. Cao et al.'s setting (RbSL's impassable
    # FetchReachObstacle), not the paper's, whose avoid regions are passable. RADT does not run in it
    # yet (its relabelling draws regions onto data collected without any, and radt.evaluate does not
    # pass it to the env), so check() refuses True; the baselines take it (radt/baselines, env.impassable).
    impassable: bool = False

    def check(self) -> None:
        _one_of(self.name, "env.name", env_names())
        _finite(self.box_width, "env.box_width", above=0)
        _int_at_least(self.n_avoid, "env.n_avoid", 1)
        if self.impassable:
            raise ConfigError(
                "env.impassable=true: Cao et al.'s solid obstacles are not wired into RADT's "
                "training and evaluation (only the baselines run in that setting: "
                "radt-lab baseline train ... env.impassable=true); use env.impassable=false"
            )


@dataclass
class DataConfig:
    path: str = "data/fetch"  # dataset folder (radt-lab collect --out)
    # how the data at `path` is made: train's message for a missing folder is the collect command with these
    steps: int = 2_000_000  # transitions to collect (paper: fetch 2M, maze 1M, cardio 60k)
    seed: int = 0
    workers: int = 2

    def check(self) -> None:
        if not self.path:
            raise ConfigError("data.path: empty; expected a dataset folder (radt-lab collect ENV --out PATH)")
        _int_at_least(self.steps, "data.steps", 1)
        _int_at_least(self.seed, "data.seed", 0)
        _int_at_least(self.workers, "data.workers", 1)


@dataclass
class RelabelConfig:
    sampler: str = "uniform"  # uniform | limited | contour
    w_max: float = 0.16  # maximum avoid box width (paper Alg. 1)
    n_avoid_min: int = 1  # boxes per prompt are drawn from [n_avoid_min, n_avoid_max]
    n_avoid_max: int = 1
    mode: str = "paired"  # paired (the paper: relabel once, each trajectory with z=1 and z=0) | per_batch
    max_retries: int = 64  # pass two: re-samples before a box is built to give the wanted z directly
    random_prefix: bool = False  # MGPO: goal = last state of a random prefix, trajectory cut there
    min_prefix: int = 1
    prefix_sampling: str = "uniform"  # uniform (MGPO) | loguniform (P(l) ~ 1/l: more short prefixes)
    # Ours: this share of the random-prefix draws keeps the whole trajectory, so the goal is its last
    # state s_T (the paper's own relabel). Log-uniform prefixes make a goal at a long trajectory's end
    # rare, and a stitched far walk (radt-lab dataset stitch) says where to go only towards that end.
    last_state_fraction: float = 0.0
    # Not the paper's: reject boxes that contain the goal (an infeasible reach-avoid task, which the
    # evaluation never poses). With short random prefixes about half the z = 0 prompts are such.
    goal_outside_boxes: bool = False
    # Not the paper's (an ablation): train on the z = 1 prompts only, so a box is only ever a region the
    # trajectory stays out of (the z = 0 half shows boxes the trajectory passes through).
    z_one_only: bool = False
    # sampler=path (radt/data/on_path.py, ours): windows per trajectory, box draws per window, window
    # lengths (log-uniform), the narrowest width (the widest is w_max)
    path_windows: int = 16
    path_draws: int = 8
    path_crossing_share: float = 0.8  # share of on-path prompts whose box crosses the start -> goal segment
    path_min_len: int = 4
    path_max_len: int = 50
    path_w_min: float = 0.08
    # the way a box is drawn along and judged against: straight (the start -> goal segment) | corridor
    # (the U-maze's cells between them) | auto (corridor in the maze, straight elsewhere)
    path_route: str = "auto"
    # mode=per_batch (ours): this share of every batch comes from a pool of on-path prompts made once
    # (the path_* settings), the rest relabelled afresh by Alg. 2 with `sampler`
    path_fraction: float = 0.0
    # Mixtures (ours): a share of the training prompts from the paper's two-pass relabel with
    # mix_sampler (uniform | limited | contour), and a share with no avoid token at all (z = 1)
    mix_sampler: str = ""
    mix_fraction: float = 0.0
    box_free_fraction: float = 0.0
    # contour rows whose trajectory has no nook: drop (both rows of the pair) | uniform (Alg. 1's default
    # sampler over the workspace, far from the trajectory: a box that teaches nothing about avoiding)
    no_nook: str = "drop"
    top_k_states: int = 20  # cardio limited-region sampler: the most frequent states
    state_margin: float = 0.001  # cardio: a state becomes a box of this margin (paper C.2)
    seed: int = 0

    def check(self) -> None:
        """The one check of the relabel settings (radt.data.relabel.check_config raises it as a RelabelError)."""
        _one_of(self.sampler, "relabel.sampler", PROMPT_SAMPLERS)
        _one_of(self.mix_sampler, "relabel.mix_sampler", ("",) + PAPER_SAMPLERS)
        _one_of(self.mode, "relabel.mode", ("paired", "per_batch"))
        _one_of(self.prefix_sampling, "relabel.prefix_sampling", ("uniform", "loguniform"))
        _one_of(self.no_nook, "relabel.no_nook", ("drop", "uniform"))
        _one_of(self.path_route, "relabel.path_route", ("auto", "straight", "corridor"))
        if self.mode == "per_batch" and (self.sampler == "path" or self.mix_fraction):
            raise ConfigError(
                "relabel.mode=per_batch relabels every batch with Alg. 2 (and path_fraction on-path "
                "prompts, box_free_fraction box-free ones); sampler=path and mix_fraction need mode=paired"
            )
        if self.mode == "per_batch" and self.path_fraction + self.box_free_fraction >= 1:
            raise ConfigError(
                f"relabel.path_fraction + box_free_fraction = {self.path_fraction + self.box_free_fraction:g}; "
                "must leave a share (< 1) of every per_batch batch for Alg. 2's prompts"
            )
        if not 0 <= self.path_fraction < 1:
            raise ConfigError(f"relabel.path_fraction: {self.path_fraction!r}; expected a share in [0, 1)")
        if self.path_fraction and self.mode != "per_batch":
            raise ConfigError(
                "relabel.path_fraction mixes on-path prompts into per_batch relabelling; with "
                "mode=paired use sampler=path (with mix_sampler for the paper's prompts)"
            )
        if not 1 <= self.n_avoid_min <= self.n_avoid_max:
            raise ConfigError(
                f"relabel.n_avoid_min/max: need 1 <= min <= max, got {self.n_avoid_min}, {self.n_avoid_max}"
            )
        _finite_nonneg(self.w_max, "relabel.w_max")
        if self.max_retries < 0:
            raise ConfigError(f"relabel.max_retries: must be >= 0, got {self.max_retries}")
        if self.min_prefix < 1:
            raise ConfigError(f"relabel.min_prefix: must be >= 1, got {self.min_prefix}")
        if not 0 <= self.last_state_fraction <= 1:
            raise ConfigError(f"relabel.last_state_fraction: {self.last_state_fraction!r}; expected a share in [0, 1]")
        if self.last_state_fraction and not self.random_prefix:
            raise ConfigError(
                "relabel.last_state_fraction needs relabel.random_prefix=true (without random prefixes "
                "every goal is already the last state)"
            )
        if self.sampler == "path" or self.path_fraction:
            if not 1 <= self.path_min_len <= self.path_max_len:
                raise ConfigError(
                    f"relabel.path_min_len/path_max_len: need 1 <= min <= max, got "
                    f"{self.path_min_len}, {self.path_max_len}"
                )
            if not 0 <= self.path_w_min <= self.w_max or self.w_max <= 0:
                raise ConfigError(
                    f"relabel.path_w_min: need 0 <= path_w_min <= w_max and w_max > 0, got "
                    f"{self.path_w_min}, w_max {self.w_max}"
                )
            if self.path_windows < 1 or self.path_draws < 1:
                raise ConfigError(
                    f"relabel.path_windows/path_draws: need >= 1, got {self.path_windows}, {self.path_draws}"
                )
            if not 0 <= self.path_crossing_share <= 1:
                raise ConfigError(
                    f"relabel.path_crossing_share: {self.path_crossing_share!r}; expected a share in [0, 1]"
                )
        for name in ("mix_fraction", "box_free_fraction"):
            v = getattr(self, name)
            if not 0 <= v < 1:
                raise ConfigError(f"relabel.{name}: {v!r}; expected a share in [0, 1)")
        if self.mix_fraction + self.box_free_fraction >= 1:
            raise ConfigError(
                f"relabel.mix_fraction + box_free_fraction = {self.mix_fraction + self.box_free_fraction:g}; "
                "must leave a share (< 1) for the sampler's own prompts"
            )
        if self.mix_fraction and not self.mix_sampler:
            raise ConfigError("relabel.mix_fraction > 0 needs relabel.mix_sampler (uniform | limited | contour)")
        _int_at_least(self.top_k_states, "relabel.top_k_states", 1)
        _finite(self.state_margin, "relabel.state_margin", at_least=0)
        _int_at_least(self.seed, "relabel.seed", 0)


@dataclass
class ModelConfig:
    n_layer: int = 4
    n_head: int = 4
    embed_dim: int = 256  # paper: 64 * n_head
    dropout: float = 0.1  # embedding, residual and MLP dropout (GPT-2's embd/resid_pdrop)
    # GPT-2 also drops attention probabilities (attn_pdrop 0.1). With dropout, torch's CPU
    # scaled_dot_product_attention leaves its fused kernel for the much slower math path (measured in
    # REPRODUCTION.md). So 0 by default; set 0.1 for GPT-2's exact regularisation (e.g. on a GPU).
    attn_dropout: float = 0.0
    adelta: float = 2.0  # attention boost added to the logits of every prompt key (Silva et al. 2024)
    max_timestep: int = 1024  # size of the timestep embedding table
    # full: E_b embeds all 2 d_s bounds (the paper). constrained (ours): the bounds of the dimensions a
    # box leaves free are zeroed after normalisation; they are the same for every box, and their
    # normalised values (the state bounds, many standard deviations out) swamp the box's own x, y, z.
    box_token: str = "full"
    # Ours: each state token also embeds where s_t lies relative to every avoid box (its offset from
    # the box centre in half-widths, in the box's dimensions), summed over boxes, each box's part
    # fading to exactly zero three half-widths out, so any number of boxes adds only what is near.
    # Attention alone must otherwise relate s_t to a box it sees only as a prompt token.
    box_relative: bool = False
    # Ours, with box_relative: the box-relative part also sees the prompt's z, so that "near this box"
    # can mean "keep out" (z = 1) or "pass through" (z = 0) without a detour through attention
    box_relative_z: bool = False
    # Ours, for discrete states (cardio), box_relative's counterpart: each state token also embeds the
    # Hamming distance from s_t to every avoid box's centre state, 0..box_hamming genes (a table row
    # per distance; with box_relative_z one per distance and z), summed over the prompt's boxes; a box
    # farther than box_hamming genes adds nothing. A state box is [s +- 0.001]: its offset in
    # half-widths (box_relative) is +-1000 in every gene that differs, and says nothing a count does not.
    # 0: off.
    box_hamming: int = 0
    # Ours: each state token also embeds s_t - g (normalised), so "which way to the goal" is an input
    # to every step rather than something attention must first compute between two tokens
    goal_relative: bool = False
    # Ours (Decision Transformer's K): 0 feeds the whole trajectory (the paper's layout); K > 0 feeds
    # the prompt and only the last K steps. Training rows are then K-step windows of trajectory
    # segments that start anywhere (goal, boxes and z relabelled on the segment), and rollouts slide
    # the window: far cheaper samples than 300-step maze episodes, so many more per CPU-hour
    context_len: int = 0
    # Ours, continuous actions (maze's pace, issue #24): 0 is the paper's head (tanh, MSE), whose target
    # is the mean of the data's actions given the context. Under a random policy that mean is the
    # uniform action tilted a little towards the goal, so the policy crawls (maze: 0.011 units a step,
    # a 6-cell trip needs ~450 of its 300 steps). N >= 2: each action dimension is classified into N
    # equal bins over [-1, 1] (cross-entropy), and the action is the bin centres weighted by
    # softmax(logits / action_temperature): 1 gives the same posterior mean, lower values move towards
    # the posterior's mode, the most likely action given the goal, which the tilt puts at full speed.
    action_bins: int = 0
    action_temperature: float = 1.0
    # Ours, a decoding choice (radt.policy.Policy reads it; no retraining): z-guidance, as classifier-free
    # guidance does with its two prompts. Each episode with an avoid box is also decoded with z flipped,
    # and the action read from logits + z_guidance * (logits - logits with z flipped) (continuous: the
    # same on the action, or on the bins' logits). Hindsight on random walks teaches "z = 0: walk into
    # the box" crisply, since every z = 0 window holds the step that entered it, but "z = 1: go around"
    # only as a slightly lower chance of that step, too little to move an argmax (cardio, issue #25);
    # guidance acts on the difference. 0: off (the paper's decoding, one pass).
    z_guidance: float = 0.0
    # Ours, a decoding choice for continuous actions (Policy reads it; no retraining): the action is
    # multiplied by action_gain and clipped to [-1, 1]. The paper's MSE head regresses the mean of the
    # random data's actions given the context, the goal's direction at a tenth of full speed (maze);
    # the gain keeps the direction and restores the pace, as a temperature below 1 does for the bins.
    # 1: off (the paper's decoding).
    action_gain: float = 1.0

    def check(self) -> None:
        _one_of(self.box_token, "model.box_token", ("full", "constrained"))
        if (
            isinstance(self.action_bins, bool)
            or not isinstance(self.action_bins, int)
            or self.action_bins < 0
            or self.action_bins == 1
        ):
            raise ConfigError(
                f"model.action_bins: {self.action_bins!r}; expected 0 (the paper's tanh head) "
                "or an integer >= 2 (bins per action dimension)"
            )
        _finite(self.action_temperature, "model.action_temperature", above=0)
        _finite(self.z_guidance, "model.z_guidance", at_least=0)
        _finite(self.action_gain, "model.action_gain", above=0)
        if isinstance(self.context_len, bool) or not isinstance(self.context_len, int) or self.context_len < 0:
            raise ConfigError(
                f"model.context_len: {self.context_len!r}; expected an integer >= 0 (0: the whole trajectory)"
            )
        for key in ("n_layer", "n_head", "embed_dim", "max_timestep"):  # a zero size fails deep in torch otherwise
            _int_at_least(getattr(self, key), f"model.{key}", 1)
        for key in ("dropout", "attn_dropout"):
            _finite(getattr(self, key), f"model.{key}", at_least=0, below=1)
        _finite(self.adelta, "model.adelta")
        if self.embed_dim % self.n_head:
            raise ConfigError(f"model.embed_dim={self.embed_dim} must be divisible by model.n_head={self.n_head}")
        if isinstance(self.box_hamming, bool) or not isinstance(self.box_hamming, int) or self.box_hamming < 0:
            raise ConfigError(f"model.box_hamming: {self.box_hamming!r}; expected an integer >= 0 (genes; 0: off)")
        if self.box_hamming and self.box_relative:
            raise ConfigError(
                "model.box_hamming and model.box_relative both describe s_t against the boxes "
                "(discrete and continuous states); set one"
            )


@dataclass
class TrainConfig:
    steps: int = 50_000
    batch_size: int = 128
    lr: float = 1e-4
    weight_decay: float = 1e-4
    scheduler: str = "cosine_warm_restarts"  # cosine_warm_restarts | lambdalr (linear warmup, then constant)
    warmup_steps: int = 500
    T_0: int = 1000
    T_mult: int = 1
    min_lr: float = 0.0  # floor of the cosine schedule
    grad_clip: float = 0.25  # MGPO / DT
    alpha: float = 1.0  # weight of the avoid-awareness BCE loss
    # Ours: steps whose straight way to the goal crosses a box (the batch's `ahead`) weigh 1 + this
    box_ahead_weight: float = 0.0
    # checkpoint evaluations also run the z0 and no-avoid prompt ablations (fetch, maze): the gate
    eval_ablations: bool = True
    # Ours (maze): checkpoint evaluations also run the on-path paired ablation (a circle on each episode's own
    # goal-only path; evaluate.paired_on_path): the MNC the circle prompt saves there, mean ± s.e.
    eval_on_path: bool = False
    # stop after this many minutes of training wall time (0: no budget), with a last checkpoint and
    # evaluation at the step reached: for runs sized by a machine's time, not by a step count
    max_minutes: float = 0.0
    # Ours: a radt checkpoint (.pt, or a run folder's chosen model) whose weights start this run: fine-
    # tuning, e.g. a goal-reaching policy on new prompts. Its env and model config must be this run's;
    # the optimiser, the schedule and the step count start afresh. A resumed run ignores it.
    init_from: str = ""

    def check(self) -> None:
        for key in ("steps", "ckpt_every", "log_every", "batch_size", "eval_episodes"):
            v = getattr(self, key)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"train.{key}: {v!r}; expected an integer >= 1")
        _one_of(self.loss_reduction, "train.loss_reduction", ("trajectory", "step"))
        _one_of(self.scheduler, "train.scheduler", ("cosine_warm_restarts", "lambdalr"))
        _one_of(self.autocast, "train.autocast", ("auto", "bf16", "off"))
        _finite_nonneg(self.max_minutes, "train.max_minutes")
        _finite_nonneg(self.box_ahead_weight, "train.box_ahead_weight")
        for key in ("lr", "weight_decay", "min_lr", "alpha"):  # NaN would train to NaN weights, silently
            _finite(getattr(self, key), f"train.{key}", at_least=0)
        _finite(self.grad_clip, "train.grad_clip", above=0)
        _int_at_least(self.warmup_steps, "train.warmup_steps", 0)
        _int_at_least(self.T_0, "train.T_0", 1)
        _int_at_least(self.T_mult, "train.T_mult", 1)
        _int_at_least(self.threads, "train.threads", 0)
        _int_at_least(self.seed, "train.seed", 0)
        # spelling only: whether this machine has the device is radt.train.resolve_device's check
        if not re.fullmatch(r"auto|cpu|cuda(:\d+)?|mps", str(self.device)):
            raise ConfigError(f"train.device: {self.device!r}; expected auto, cpu, cuda, cuda:N or mps")

    loss_reduction: str = "trajectory"  # trajectory: the paper's (1/B) sum_i (1/T_i) sum_t | step: masked mean
    ckpt_every: int = 500
    eval_episodes: int = 60  # per checkpoint
    log_every: int = 50
    device: str = "auto"  # auto | cpu | cuda
    compile: bool = False  # torch.compile the model (CUDA only helps)
    # auto: bf16 autocast on CUDA, fp32 on the CPU | bf16: also on a CPU with bf16 units (AMX,
    # AVX512-BF16; `make bench`'s train_small section says whether it pays here) | off: fp32 everywhere
    autocast: str = "auto"
    threads: int = 0  # CPU intra-op threads (0: torch's default); 1 when several runs share few cores
    seed: int = 0


@dataclass
class RecordConfig:
    sinks: list[str] = field(default_factory=list)  # rrd, mcap
    every_nth_rollout: int = 10  # record every Nth evaluation episode
    attention: bool = True
    relabel_samples: int = 16  # hull/box samples recorded at the start of training

    def check(self) -> None:
        for s in self.sinks:
            _one_of(s, "record.sinks", ("rrd", "mcap"))
        n = self.every_nth_rollout
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise ConfigError(f"record.every_nth_rollout: {n!r}; expected an integer >= 1 (1 records every episode)")
        if (
            isinstance(self.relabel_samples, bool)
            or not isinstance(self.relabel_samples, int)
            or self.relabel_samples < 0
        ):
            raise ConfigError(f"record.relabel_samples: {self.relabel_samples!r}; expected an integer >= 0")


@dataclass
class RunConfig:
    root: str = "recordings"  # where run directories are made
    name: str = ""  # empty: a readable unique name is made
    preset: str = ""  # set by the config file (e.g. fetch-small)

    def check(self) -> None:
        if not self.root:
            raise ConfigError("run.root: empty; expected the folder run directories are made in (e.g. recordings)")
        check_run_name(self.name)


@dataclass
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    data: DataConfig = field(default_factory=DataConfig)
    relabel: RelabelConfig = field(default_factory=RelabelConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    record: RecordConfig = field(default_factory=RecordConfig)
    run: RunConfig = field(default_factory=RunConfig)


def _check(cfg: Config) -> Config:
    """Every section checks itself; a ConfigError names the field, the value and what was expected."""
    for section in (cfg.env, cfg.data, cfg.relabel, cfg.model, cfg.train, cfg.record, cfg.run):
        section.check()
    if cfg.train.eval_on_path and not _entry(cfg.env.name).on_path_eval:
        raise ConfigError(
            f"train.eval_on_path=true puts a circle on the policy's own path, which only "
            f"{' and '.join(n for n in env_names() if _entry(n).on_path_eval)} can take; env.name is "
            f"{cfg.env.name!r} (set it false)"
        )
    if cfg.model.context_len and cfg.relabel.mode != "per_batch":
        # paired prompts are prefixes from step 0: their first K steps alone would never train a later step
        raise ConfigError(
            f"model.context_len={cfg.model.context_len} needs relabel.mode=per_batch (segments that "
            f"start anywhere), got relabel.mode={cfg.relabel.mode!r}"
        )
    return cfg


def _split_dotlist(overrides: list[str]) -> list[str]:
    out = []
    for o in overrides:
        if "=" not in o:
            raise ConfigError(f"override {o!r}: expected key=value, e.g. train.steps=2000")
        key, value = o.split("=", 1)
        # `record=rrd,mcap` is the documented shorthand for record.sinks=[rrd,mcap]
        if key == "record":
            o = f"record.sinks=[{value}]" if value else "record.sinks=[]"
        out.append(o)
    return out


# Sections that configs made before they were retired still carry: `eval` (episodes, seeds, suite),
# which nothing read (`radt-lab eval` takes its own flags, checkpoint evaluations train.eval_episodes).
# They are dropped on reading, so old run folders and checkpoints still load.
_RETIRED = ("eval",)


def _without_retired(node):
    for key in _RETIRED:
        if key in node:
            node.pop(key)
    return node


def load_structured(
    cls,
    path: str | Path | None = None,
    overrides: list[str] | tuple[str, ...] = (),
    on_file: Callable[[Any], Any] = lambda node: node,
):
    """Dataclass `cls` defaults <- YAML file (through `on_file`) <- `key=value` overrides, unchecked;
    an unknown key or a wrong type is a ConfigError naming it. radt's Config and the baselines' load so."""
    base = OmegaConf.structured(cls)
    try:
        if path is not None:
            node = read_yaml(path, "config file")
            if not OmegaConf.is_dict(node):
                raise ConfigError(
                    f"config file {str(path)!r}: expected a mapping of sections (env:, train:, ...) "
                    f"at the top, got {type(OmegaConf.to_container(node)).__name__}"
                )
            base = OmegaConf.merge(base, on_file(node))
        if overrides:
            base = OmegaConf.merge(base, OmegaConf.from_dotlist(_split_dotlist(list(overrides))))
        return OmegaConf.to_object(base)
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None)
        where = f"{key}: " if key else ""
        raise ConfigError(f"{where}{str(e).splitlines()[0]} (check the key name and the value's type)") from None


def read_yaml(path: str | Path, what: str = "YAML file"):
    """An OmegaConf node from a YAML file, or a ConfigError (a ValueError) in one line for a missing
    file, a folder, an unreadable or non-UTF-8 file, or text that is not YAML (README.md, a cut-off
    bracket), naming the file and the line. Configs and sweep files are read so."""
    import yaml

    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{what} {str(p)!r} does not exist")
    if not p.is_file():
        raise ConfigError(f"{what} {str(p)!r} is a folder, not a YAML file")
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{what} {str(p)!r} cannot be read as text ({type(e).__name__}: {e})") from None
    try:
        # OmegaConf's own YAML loader (it reads 1e-4 as a float, as the configs expect)
        node = OmegaConf.load(io.StringIO(text)) if text.strip() else OmegaConf.create({})
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        why = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ConfigError(f"{what} {str(p)!r} is not valid YAML{at}: {why}") from None
    except (OmegaConfBaseException, ValueError) as e:  # YAML that is a scalar (a plain sentence), ...
        raise ConfigError(f"{what} {str(p)!r}: expected a YAML mapping, got {str(e).splitlines()[0]}") from None
    return node


def load(path: str | Path | None = None, overrides: list[str] | tuple[str, ...] = ()) -> Config:
    """Dataclass defaults <- YAML file <- `key=value` overrides; returns a checked Config."""
    return _check(load_structured(Config, path, overrides, _without_retired))


def from_dict(d: dict[str, Any]) -> Config:
    """Rebuild a Config from `to_dict` output (a checkpoint or a run's config.yaml)."""
    try:
        base = OmegaConf.merge(OmegaConf.structured(Config), _without_retired(OmegaConf.create(d)))
        cfg = OmegaConf.to_object(base)
    except OmegaConfBaseException as e:
        key = getattr(e, "full_key", None)
        raise ConfigError(f"{key + ': ' if key else ''}{str(e).splitlines()[0]}") from None
    return _check(cfg)


def to_dict(cfg: Config) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def to_yaml(cfg: Config) -> str:
    return OmegaConf.to_yaml(OmegaConf.structured(cfg))


def flatten(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1}: for comparing configs key by key."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out
