"""Model benchmarks, fetch-sized (the paper's fetch model: 4 layers, 4 heads, d_h 256; d_s 10, d_a 4,
one avoid box, 50-step episodes). Each compares against its baseline in the same run.

- train_throughput: tokens/s of one training step (forward, loss, backward, AdamW) of RADT against a
  reference Decision Transformer built on transformers' GPT2Model at the same size and sequence
  length (MGPO's GoalTransformer: prompt vectors, interleaved (s, a), GPT2Model on inputs_embeds).
- rollout_latency: one re-prompted 50-step rollout (Policy.reset with a new goal and box, then 50
  Policy.act with the KV cache), B = 1. The environment step is a stand-in of zero cost (states are
  drawn in advance), so the figures are pure model time plus the Policy's numpy/torch conversions.
- batched_vs_serial: 60 episodes of 50 steps at once with the cache (one batched call per step)
  against one episode at a time without a cache (a full forward over the growing sequence per
  step), model time only.

transformers is a benchmark dependency (`pip install -e '.[bench]'`); this module imports without it
and only train_throughput needs it.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from radt.config import ModelConfig
from radt.envs import spec as env_spec
from radt.model import RADT
from radt.policy import Policy

try:  # bench-only dependency
    from transformers import GPT2Config, GPT2Model
except ImportError:  # pragma: no cover - depends on the environment
    GPT2Config = GPT2Model = None

T = 50  # fetch episode length
N_BOX = 1


def _device() -> torch.device:
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def fetch_model(device=None, dropout: float = 0.1) -> RADT:
    sp = env_spec("fetch")
    cfg = ModelConfig(n_layer=4, n_head=4, embed_dim=256, dropout=dropout, adelta=2.0)
    m = RADT(cfg, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps, box_dims=sp.box_dims)
    return m.to(device or _device())


def fetch_batch(B: int, device, seed: int = 0) -> dict[str, torch.Tensor]:
    sp = env_spec("fetch")
    g = torch.Generator().manual_seed(seed)
    lo, hi = torch.as_tensor(sp.state_low), torch.as_tensor(sp.state_high)
    u = lambda *shape: torch.rand(*shape, generator=g)  # noqa: E731
    c = lo + (hi - lo) * u(B, N_BOX, sp.state_dim)
    b = {
        "states": lo + (hi - lo) * u(B, T, sp.state_dim),
        "actions": u(B, T, sp.action_dim) * 2 - 1,
        "timesteps": torch.arange(T).expand(B, T).clone(),
        "traj_mask": torch.ones(B, T, dtype=torch.bool),
        "goal": lo + (hi - lo) * u(B, sp.state_dim),
        "boxes": torch.cat([c - 0.08, c + 0.08], dim=-1),
        "box_mask": torch.ones(B, N_BOX, dtype=torch.bool),
        "z": torch.ones(B, dtype=torch.long),
        "k": (u(B, T) > 0.2).float(),
    }
    return {k: v.to(device) for k, v in b.items()}


# -- reference Decision Transformer (MGPO's GoalTransformer on transformers' GPT2Model) -------------


class ReferenceDT(nn.Module):
    """What RADT would be written as on top of transformers, MGPO-style: one Linear for every prompt
    vector (boxes and goal, zero-padded to 2 d_s), timestep embeddings on (s, a), embed LayerNorm,
    GPT2Model on inputs_embeds with an attention mask, tanh action head on the state outputs.
    No attention boost (GPT2Model has no hook for it) and no k head: it does strictly less work."""

    def __init__(self, cfg: ModelConfig, state_dim: int, action_dim: int, max_timestep: int = 1024):
        super().__init__()
        if GPT2Model is None:
            raise ImportError("the reference Decision Transformer needs transformers: pip install -e '.[bench]'")
        H = cfg.embed_dim
        gcfg = GPT2Config(
            vocab_size=1,
            n_embd=H,
            n_layer=cfg.n_layer,
            n_head=cfg.n_head,
            n_inner=4 * H,
            activation_function="gelu_new",
            n_positions=1024,
            resid_pdrop=cfg.dropout,
            attn_pdrop=cfg.dropout,
            embd_pdrop=cfg.dropout,
        )
        self.gpt = GPT2Model(gcfg)
        self.state_dim = state_dim
        self.embed_timestep = nn.Embedding(max_timestep, H)
        self.embed_state = nn.Linear(state_dim, H)
        self.embed_action = nn.Linear(action_dim, H)
        self.embed_prompt = nn.Linear(2 * state_dim, H)
        self.embed_ln = nn.LayerNorm(H)
        self.predict_action = nn.Sequential(nn.Linear(H, action_dim), nn.Tanh())

    def forward(self, b: dict[str, torch.Tensor]) -> torch.Tensor:
        B, T_, _ = b["states"].shape
        t = self.embed_timestep(b["timesteps"])
        s = self.embed_state(b["states"]) + t
        a = self.embed_action(b["actions"]) + t
        traj = self.embed_ln(torch.stack([s, a], dim=2).reshape(B, 2 * T_, -1))
        goal = torch.cat([b["goal"], torch.zeros_like(b["goal"])], dim=-1)[:, None]
        prompt_vec = torch.cat([b["boxes"], goal], dim=1)  # (B, N + 1, 2 d_s)
        # z, i_b, i_g, e as four more prompt vectors, so that the sequence is as long as RADT's
        marks = torch.zeros(B, 4, 2 * self.state_dim, device=goal.device)
        prompt = self.embed_prompt(torch.cat([marks, prompt_vec], dim=1))
        P = prompt.shape[1]
        mask = torch.cat(
            [
                torch.ones(B, 4, device=goal.device),
                b["box_mask"].float(),
                torch.ones(B, 1, device=goal.device),
                b["traj_mask"].float().repeat_interleave(2, 1),
            ],
            1,
        )
        h = self.gpt(inputs_embeds=torch.cat([prompt, traj], dim=1), attention_mask=mask).last_hidden_state
        return self.predict_action(h[:, P::2])

    def loss(self, pred, b):
        m = b["traj_mask"][..., None].float()
        return ((pred - b["actions"]) ** 2 * m).sum() / (m.sum() * pred.shape[-1])


def train_throughput(quick: bool = False) -> dict:
    """Tokens/s of a training step, RADT vs the reference DT, interleaved to share the machine's noise."""
    device = _device()
    B = 16 if quick else 128
    reps = 3 if quick else 10
    torch.manual_seed(0)
    ours = fetch_model(device).train()
    ref = ReferenceDT(ours.cfg, ours.state_dim, ours.action_dim).to(device).train()
    batch = fetch_batch(B, device)
    autocast = (
        torch.autocast("cuda", dtype=torch.bfloat16) if device.type == "cuda" else torch.autocast("cpu", enabled=False)
    )

    def training_step(loss_of, ctx):
        def step(opt):
            with ctx:
                loss = loss_of()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        return step

    ours_loss = lambda: ours.loss(ours.forward_batch(batch), batch)[0]  # noqa: E731
    ref_loss = lambda: ref.loss(ref(batch), batch)  # noqa: E731
    opts = {"ours": torch.optim.AdamW(ours.parameters(), lr=1e-4), "ref": torch.optim.AdamW(ref.parameters(), lr=1e-4)}
    steps = {"ours": training_step(ours_loss, autocast), "ref": training_step(ref_loss, autocast)}
    if device.type == "cpu" and torch.ops.mkldnn._is_mkldnn_bf16_supported():
        # a CPU with bf16 matrix units (AVX512-BF16 / AMX): both models under bf16 autocast as well
        bf16 = lambda: torch.autocast("cpu", dtype=torch.bfloat16)  # noqa: E731
        steps["ours_bf16"], opts["ours_bf16"] = training_step(ours_loss, bf16()), opts["ours"]
        steps["ref_bf16"], opts["ref_bf16"] = training_step(ref_loss, bf16()), opts["ref"]
    if device.type == "cuda":  # what `train.compile=true` gives (on the CPU compiling alone takes minutes)
        compiled = torch.compile(ours)

        def step_compiled(opt):
            with autocast:
                loss, _ = ours.loss(compiled(**{k: v for k, v in batch.items() if k != "k"}), batch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

        steps["ours_compiled"] = step_compiled
        opts["ours_compiled"] = opts["ours"]
    times: dict[str, list[float]] = {name: [] for name in steps}
    for name in steps:  # warm-up (allocator, kernels, compilation)
        for _ in range(3):
            steps[name](opts[name])
    _sync(device)
    for _ in range(reps):
        for name in steps:
            t0 = time.perf_counter()
            steps[name](opts[name])
            _sync(device)
            times[name].append(time.perf_counter() - t0)
    tokens = B * (N_BOX + 5 + 2 * T)
    ours_tps = tokens / float(np.median(times["ours"]))
    ref_tps = tokens / float(np.median(times["ref"]))
    extra = {}
    if "ours_bf16" in times:
        extra["ours_bf16_tokens_per_s"] = tokens / float(np.median(times["ours_bf16"]))
        extra["reference_bf16_tokens_per_s"] = tokens / float(np.median(times["ref_bf16"]))
        extra["bf16_speedup"] = extra["ours_bf16_tokens_per_s"] / extra["reference_bf16_tokens_per_s"]
    if "ours_compiled" in times:
        extra["ours_compiled_tokens_per_s"] = tokens / float(np.median(times["ours_compiled"]))
        extra["compiled_speedup"] = extra["ours_compiled_tokens_per_s"] / ref_tps
    return {
        "device": str(device),
        "threads": torch.get_num_threads(),
        "batch": B,
        "tokens_per_sequence": N_BOX + 5 + 2 * T,
        "ours_tokens_per_s": ours_tps,
        "reference_tokens_per_s": ref_tps,
        "speedup": ours_tps / ref_tps,
        "ours_params": sum(p.numel() for p in ours.parameters()),
        "reference_params": sum(p.numel() for p in ref.parameters()),
        "reference_attention": getattr(ref.gpt.config, "_attn_implementation", "?"),
        "timed_steps_each": reps,
        **extra,
    }


# -- rollouts ----------------------------------------------------------------------------------------


def _prompts(B: int, seed: int):
    sp = env_spec("fetch")
    rng = np.random.default_rng(seed)
    goal = rng.uniform(sp.state_low, sp.state_high, (B, sp.state_dim)).astype(np.float32)
    c = rng.uniform(sp.state_low, sp.state_high, (B, N_BOX, sp.state_dim)).astype(np.float32)
    half = (sp.state_high - sp.state_low) * 0.05
    return goal, np.concatenate([c - half, c + half], axis=-1)


def _states(B: int, seed: int) -> np.ndarray:
    """The stand-in environment: states drawn in advance, so an env step costs nothing."""
    sp = env_spec("fetch")
    return np.random.default_rng(seed).uniform(sp.state_low, sp.state_high, (T, B, sp.state_dim)).astype(np.float32)


def rollout_latency(quick: bool = False) -> dict:
    """Latency of one re-prompted 50-step rollout (reset + 50 act), B = 1, env step cost 0.

    Measured with one intra-op thread and with torch's default: at B = 1 every matmul is a
    matrix-vector product bound by memory bandwidth, and on a shared, loaded machine OpenMP's
    spin-waiting threads can make the default many times slower (seen here: p95 10 s vs 0.1 s).
    """
    device = torch.device("cpu")  # the lab's interactive path; the target is a CPU figure
    torch.manual_seed(0)
    policy = Policy(fetch_model(device, dropout=0.0), env_spec("fetch"), {})
    reps = 5 if quick else 30
    default_threads = torch.get_num_threads()
    out = {
        "device": str(device),
        "rollouts": reps,
        "env_step_cost": "0 (pure model time)",
        "default_threads": default_threads,
    }
    try:
        for threads in sorted({1, default_threads}):
            torch.set_num_threads(threads)
            for attention in (False, True):
                rollout_ms, step_ms = [], []
                for r in range(reps + 1):
                    goal, boxes = _prompts(1, seed=r)  # a new prompt each time: re-prompting
                    S = _states(1, seed=r)
                    t0 = time.perf_counter()
                    policy.reset(goal, boxes)
                    for t in range(T):
                        ts = time.perf_counter()
                        policy.act(S[t], return_attention=attention)
                        if r:
                            step_ms.append((time.perf_counter() - ts) * 1e3)
                    if r:  # the first rollout warms up
                        rollout_ms.append((time.perf_counter() - t0) * 1e3)
                key = f"threads{threads}_" + ("attention_" if attention else "")
                out[f"{key}rollout_p50_ms"] = float(np.percentile(rollout_ms, 50))
                out[f"{key}rollout_p95_ms"] = float(np.percentile(rollout_ms, 95))
                out[f"{key}step_p50_ms"] = float(np.percentile(step_ms, 50))
                out[f"{key}step_p95_ms"] = float(np.percentile(step_ms, 95))
    finally:
        torch.set_num_threads(default_threads)
    return out


def batched_vs_serial(quick: bool = False) -> dict:
    """60 episodes at once with the cache vs one at a time with a full forward per step."""
    device = _device()
    torch.manual_seed(0)
    model = fetch_model(device, dropout=0.0).eval()
    policy = Policy(model, env_spec("fetch"), {})
    E = 60
    goal, boxes = _prompts(E, seed=0)
    S = _states(E, seed=1)  # (T, E, d_s)

    _sync(device)
    t0 = time.perf_counter()
    policy.reset(goal, boxes)
    for t in range(T):
        policy.act(S[t])
    _sync(device)
    t_batched = time.perf_counter() - t0

    serial_eps = 6 if quick else E
    d_a = model.action_dim
    tt = lambda x: torch.as_tensor(x, device=device)  # noqa: E731
    _sync(device)
    t0 = time.perf_counter()
    with torch.no_grad():
        for i in range(serial_eps):
            g, b = tt(goal[i : i + 1]), tt(boxes[i : i + 1])
            bm = torch.ones(1, N_BOX, dtype=torch.bool, device=device)
            z = torch.ones(1, dtype=torch.long, device=device)
            states = tt(S[:, i])[None]  # (1, T, d_s)
            actions = torch.zeros(1, T, d_a, device=device)
            for t in range(T):
                out = model(
                    states[:, : t + 1],
                    actions[:, : t + 1],
                    torch.arange(t + 1, device=device)[None],
                    torch.ones(1, t + 1, dtype=torch.bool, device=device),
                    g,
                    b,
                    bm,
                    z,
                )
                actions[:, t] = out["action"][:, t].clamp(-1, 1)  # a_t is only read from step t + 1 on
    _sync(device)
    t_serial = (time.perf_counter() - t0) * E / serial_eps
    return {
        "device": str(device),
        "threads": torch.get_num_threads(),
        "episodes": E,
        "steps": T,
        "batched_cached_s": t_batched,
        "serial_uncached_s": t_serial,
        "serial_episodes_timed": serial_eps,
        "serial_note": "extrapolated to 60 episodes" if serial_eps < E else "all 60 timed",
        "speedup": t_serial / t_batched,
    }


def small_train_speed(quick: bool = False) -> dict:
    """Training steps/s of the fetch-small preset's model (configs/fetch-small.yaml) at its batch size,
    fp32 against bf16 autocast on a CPU with bf16 units (train.autocast=bf16), interleaved repetitions
    on the same batch so both see the machine's noise alike."""
    from radt.config import load
    from radt.train import autocast_context

    device = _device()
    cfg = load(Path(__file__).resolve().parents[1] / "configs" / "fetch-small.yaml")
    sp = env_spec("fetch")
    torch.manual_seed(0)
    model = (
        RADT(cfg.model, sp.state_dim, sp.action_dim, sp.discrete, max_len=sp.max_episode_steps, box_dims=sp.box_dims)
        .to(device)
        .train()
    )
    mean, std = torch.zeros(sp.state_dim), torch.ones(sp.state_dim)
    model.set_normalizer(mean, std)
    batch = fetch_batch(cfg.train.batch_size, device)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    modes = ["off"] + (["bf16"] if device.type == "cuda" or torch.ops.mkldnn._is_mkldnn_bf16_supported() else [])
    n, reps = (5, 2) if quick else (30, 5)
    times = {m: [] for m in modes}
    for _ in range(reps):
        for m in modes:
            ctx = autocast_context(m, device)
            t0 = time.perf_counter()
            for _ in range(n):
                with ctx:
                    loss, _ = model.loss(model.forward_batch(batch), batch, reduction=cfg.train.loss_reduction)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            _sync(device)
            times[m].append(n / (time.perf_counter() - t0))
    out = {
        "device": str(device),
        "batch": cfg.train.batch_size,
        "threads": torch.get_num_threads(),
        "model": f"{cfg.model.n_layer}x{cfg.model.embed_dim}, {cfg.model.n_head} head(s)",
    }
    for m in modes:
        out[f"{m}_steps_per_s"] = round(float(np.median(times[m])), 1)
    if "bf16" in modes:
        out["bf16_speedup"] = round(out["bf16_steps_per_s"] / out["off_steps_per_s"], 2)
    return out
