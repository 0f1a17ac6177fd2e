"""The RADT transformer: prompt tokens, attention boosting, action and avoid-awareness heads, KV cache.

One row of the sequence (paper section 3.1, appendix B.1):

    z, i_b, b_0 .. b_{n-1}, i_g, g, e,  s_0, a_0, s_1, a_1, ..., s_{T-1}, a_{T-1}
    '----- prompt: P = n + 5 tokens ---' '----------- trajectory: 2T tokens -----------'

The action a_t and the avoid-awareness k_t (1 = s_t lies outside every avoid box) are read from the
output at s_t, which sees the prompt, s_0..s_t and a_0..a_{t-1}.

Embeddings, as appendix B.1 describes them:
- z: one-hot ([1, 0] for z = 1, [0, 1] for z = 0) times E_z (2 x d_h): a lookup of row 1 - z.
- i_b, i_g: the one-hots [1, 0] and [0, 1] times E_i (2 x d_h): rows 0 and 1 of one table.
- e: a learned vector. Boxes: E_b (2 d_s x d_h); goal: E_g (d_s x d_h), both plain matrices (no bias).
- states: a linear layer; actions: a linear layer, or a table of the action index when discrete;
  both plus a learned timestep embedding, then a LayerNorm (as the Decision Transformer does).
Prompt tokens get no positional embedding and no LayerNorm (as MGPO concatenates its prompt after the
trajectory's LayerNorm): they are identified by their type embeddings and their place before e.

Attention is GPT-2's (pre-LayerNorm blocks, GELU MLP of 4 d_h, dropout) with one additive float bias,
shared by all layers and heads, that holds
- the causal mask (-inf above the diagonal),
- the key padding mask (-inf on padded boxes and padded trajectory steps; z is never padding, so no
  row is fully masked and the softmax never sees a row of -inf),
- attention boosting (Silva et al. 2024): `adelta` added to the logit of every key that is a prompt
  token, for every query. Inside the prompt this shifts a whole row by a constant and changes
  nothing; for trajectory queries it moves attention mass towards the prompt.

States, goals and boxes are normalised inside `forward` with the `state_mean` / `state_std` buffers
(a box is two states: its lower and upper corners). The map is the same increasing affine map per
dimension for all three, so containment is preserved and a box's free dimensions (set to the state
bounds) stay at the normalised bounds.

Rollouts use the key/value cache: `start` runs the prompt once, `step` feeds only the new tokens
([s_0], then [a_{t-1}, s_t]) and returns what a full forward would return at s_t.

Options that are ours, not the paper's (each off by default, so the paper's layout stays the default):
- box_relative / box_relative_z: s_t relative to each box, added to its state token;
- box_hamming (discrete states): s_t's Hamming distance to each box's centre state, embedded, the same way;
- goal_relative: s_t - g added to every state token;
- context_len K (the Decision Transformer's K): only the last K steps after the prompt. The prompt's
  keys and values never depend on the trajectory, so a slid window re-feeds its 2K - 1 tokens after
  the cached prompt and gets what a full forward over prompt + window gives, as in training.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from radt.config import ModelConfig

# Tokens in the prompt besides the boxes: z, i_b, i_g, g, e.
N_PROMPT_FIXED = 5


def token_labels(n_boxes: int, length: int, first_step: int = 0) -> list[str]:
    """Labels of the first `length` tokens of a sequence with `n_boxes` box tokens, whose trajectory
    starts at step `first_step` (a sliding window's oldest step)."""
    labels = ["z", "i_b", *(f"box[{j}]" for j in range(n_boxes)), "i_g", "goal", "e"]
    t = first_step
    while len(labels) < length:
        labels += [f"s_{t}", f"a_{t}"]
        t += 1
    return labels[:length]


def attention_bias(key_valid: torch.Tensor, n_prompt: int, q_start: int, adelta: float) -> torch.Tensor:
    """The additive attention bias of queries at positions q_start..K-1 over keys 0..K-1.

    key_valid: (B, K) bool, False for padding. Returns (B, 1, K - q_start, K) float32: -inf where a
    key lies in the query's future or is padding, else `adelta` on prompt keys and 0 elsewhere.
    The full forward uses q_start = 0; a cached step uses the position of its first new token.
    """
    B, K = key_valid.shape
    pos = torch.arange(K, device=key_valid.device)
    allowed = (pos[None, :] <= pos[q_start:, None])[None] & key_valid[:, None, :]  # (B, Q, K)
    bias = torch.zeros(K, device=key_valid.device)
    bias[:n_prompt] = adelta
    bias = bias.expand(B, K - q_start, K).masked_fill(~allowed, float("-inf"))
    return bias[:, None]


# ----------------------------------------------------------------------------------------------
# Key/value cache for incremental decoding


@dataclass
class KVCache:
    """Per-layer keys and values of the tokens fed so far, for a batch of episodes.

    Buffers are allocated for `capacity` tokens and doubled when a rollout runs longer.
    """

    n_boxes: int
    capacity: int
    key_valid: torch.Tensor  # (B, capacity) bool
    keys: list[torch.Tensor | None] = field(default_factory=list)  # per layer (B, H, capacity, head_dim)
    values: list[torch.Tensor | None] = field(default_factory=list)
    length: int = 0  # tokens written
    steps: int = 0  # states fed
    last_timestep: torch.Tensor | None = None  # (B,) timestep of the last state: the next a_{t-1}'s
    boxes: torch.Tensor | None = None  # (B, N, 2 d_s) the prompt's boxes (model.box_relative reads them)
    box_mask: torch.Tensor | None = None
    z: torch.Tensor | None = None  # (B,) the prompt's z (model.box_relative_z reads it)
    goal: torch.Tensor | None = None  # (B, d_s) the prompt's goal (model.goal_relative reads it)
    # model.context_len > 0: the raw steps of the window, re-fed when it slides
    window: dict[str, torch.Tensor] = field(
        default_factory=dict
    )  # states (B, n, d_s), timesteps (B, n), actions (B, n - 1, ...)

    @property
    def n_prompt(self) -> int:
        return self.n_boxes + N_PROMPT_FIXED

    @property
    def batch_size(self) -> int:
        return self.key_valid.shape[0]

    def reserve(self, n_new: int) -> None:
        need = self.length + n_new
        if need <= self.capacity:
            return
        new_cap = max(need, 2 * self.capacity)
        grow = new_cap - self.capacity
        self.key_valid = torch.cat([self.key_valid, self.key_valid.new_zeros(self.batch_size, grow)], dim=1)
        for store in (self.keys, self.values):
            for i, buf in enumerate(store):
                if buf is not None:
                    B, H, _, hd = buf.shape
                    store[i] = torch.cat([buf, buf.new_zeros(B, H, grow, hd)], dim=2)
        self.capacity = new_cap

    def write(self, layer: int, k: torch.Tensor, v: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Store the new tokens' (B, H, q, hd) keys/values at [length, length + q); return all so far."""
        if self.keys[layer] is None:
            B, H, _, hd = k.shape
            self.keys[layer] = k.new_zeros(B, H, self.capacity, hd)
            self.values[layer] = v.new_zeros(B, H, self.capacity, hd)
        end = self.length + k.shape[2]
        self.keys[layer][:, :, self.length : end] = k
        self.values[layer][:, :, self.length : end] = v
        return self.keys[layer][:, :, :end], self.values[layer][:, :, :end]


# ----------------------------------------------------------------------------------------------
# The transformer (GPT-2 blocks)


class CausalSelfAttention(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.n_head = cfg.n_head
        self.c_attn = nn.Linear(cfg.embed_dim, 3 * cfg.embed_dim)
        self.c_proj = nn.Linear(cfg.embed_dim, cfg.embed_dim)
        self.attn_pdrop = cfg.attn_dropout
        self.attn_dropout = nn.Dropout(cfg.attn_dropout)
        self.resid_dropout = nn.Dropout(cfg.dropout)

    def forward(
        self,
        x,
        bias,
        cache: KVCache | None = None,
        layer: int = 0,
        return_attention: bool = False,
        rows: slice | None = None,
    ):
        """rows: compute only these query positions (keys and values still come from every token)."""
        B, S, C = x.shape
        if rows is None:
            q, k, v = self.c_attn(x).split(C, dim=2)
        else:
            w, b = self.c_attn.weight, self.c_attn.bias
            q = F.linear(x[:, rows], w[:C], b[:C])
            k, v = F.linear(x, w[C:], b[C:]).split(C, dim=2)
            bias = bias[:, :, rows]
        heads = lambda t: t.view(B, t.shape[1], self.n_head, C // self.n_head).transpose(1, 2)  # noqa: E731
        q, k, v = heads(q), heads(k), heads(v)  # (B, H, Q or S, hd)
        if cache is not None:
            k, v = cache.write(layer, k, v)  # (B, H, K, hd): every token so far
        bias = bias.to(q.dtype)
        if return_attention:
            # The probabilities themselves are wanted, so compute them explicitly (softmax in fp32
            # at least, also under bf16 autocast).
            logits = (q @ k.transpose(-2, -1)) * (1.0 / math.sqrt(k.shape[-1])) + bias
            att = logits.to(torch.promote_types(logits.dtype, torch.float32)).softmax(dim=-1)  # (B, H, Q, K)
            y = self.attn_dropout(att.to(v.dtype)) @ v
        else:
            att = None
            p = self.attn_pdrop if self.training else 0.0
            y = F.scaled_dot_product_attention(q, k, v, attn_mask=bias, dropout_p=p)
        y = y.transpose(1, 2).reshape(B, q.shape[2], C)
        return self.resid_dropout(self.c_proj(y)), att


class MLP(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.c_fc = nn.Linear(cfg.embed_dim, 4 * cfg.embed_dim)
        self.gelu = nn.GELU(approximate="tanh")  # GPT-2's "gelu_new", the HuggingFace default
        self.c_proj = nn.Linear(4 * cfg.embed_dim, cfg.embed_dim)
        self.dropout = nn.Dropout(cfg.dropout)

    def forward(self, x):
        return self.dropout(self.c_proj(self.gelu(self.c_fc(x))))


class Block(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.ln_1 = nn.LayerNorm(cfg.embed_dim)
        self.attn = CausalSelfAttention(cfg)
        self.ln_2 = nn.LayerNorm(cfg.embed_dim)
        self.mlp = MLP(cfg)

    def forward(self, x, bias, cache=None, layer=0, return_attention=False, rows=None):
        a, att = self.attn(self.ln_1(x), bias, cache, layer, return_attention, rows)
        x = (x if rows is None else x[:, rows]) + a
        x = x + self.mlp(self.ln_2(x))
        return x, att


# ----------------------------------------------------------------------------------------------
# RADT


class RADT(nn.Module):
    """The Reach-Avoid Decision Transformer.

    state_dim: d_s. action_dim: the action vector's size, or the number of actions when `discrete`.
    max_len: the longest trajectory (in steps) a rollout is expected to feed; it sizes the KV cache
    (which grows past it if needed) and must fit the timestep table (cfg.max_timestep).
    """

    def __init__(
        self,
        cfg: ModelConfig,
        state_dim: int,
        action_dim: int,
        discrete: bool,
        max_len: int,
        box_dims: tuple[int, ...] | None = None,
    ):
        super().__init__()
        for name, value in (("state_dim", state_dim), ("action_dim", action_dim), ("max_len", max_len)):
            if int(value) < 1:
                raise ValueError(f"RADT: {name} must be >= 1, got {value}")
        if cfg.embed_dim % cfg.n_head:
            raise ValueError(f"RADT: embed_dim={cfg.embed_dim} must be divisible by n_head={cfg.n_head}")
        if max_len > cfg.max_timestep:
            raise ValueError(
                f"RADT: max_len={max_len} steps need timesteps up to {max_len - 1}, but the timestep "
                f"table has max_timestep={cfg.max_timestep} rows; raise model.max_timestep"
            )
        self.cfg = cfg
        self.state_dim, self.action_dim, self.discrete = int(state_dim), int(action_dim), bool(discrete)
        self.max_len = int(max_len)
        self.adelta = cfg.adelta
        d = cfg.embed_dim

        # Dataset statistics (set_normalizer), saved with the weights.
        self.register_buffer("state_mean", torch.zeros(state_dim))
        self.register_buffer("state_std", torch.ones(state_dim))
        # box_token "constrained": which dimensions of a box's corners E_b sees (the env's box_dims).
        # Not saved: it follows from the config and the env, so checkpoints stay as they were.
        if (cfg.box_token == "constrained" or cfg.box_relative or cfg.box_hamming) and box_dims is None:
            raise ValueError(
                "RADT: model.box_token=constrained, box_relative and box_hamming need box_dims (the env spec's)"
            )
        if cfg.box_hamming and not discrete:
            raise ValueError(
                f"RADT: model.box_hamming={cfg.box_hamming} counts genes of binary states; this "
                "environment's states are continuous (use model.box_relative)"
            )
        keep = torch.ones(state_dim)
        if cfg.box_token == "constrained":
            keep = torch.zeros(state_dim)
            keep[list(box_dims)] = 1.0
        self.register_buffer("box_keep", keep.repeat(2), persistent=False)

        # Prompt embeddings (appendix B.1).
        self.embed_z = nn.Embedding(2, d)  # E_z; row 0 is z = 1's one-hot [1, 0], row 1 is z = 0's
        self.embed_i = nn.Embedding(2, d)  # E_i; row 0 is i_b, row 1 is i_g
        self.embed_e = nn.Parameter(torch.zeros(d))  # e
        self.embed_box = nn.Linear(2 * state_dim, d, bias=False)  # E_b
        self.embed_goal = nn.Linear(state_dim, d, bias=False)  # E_g
        # Trajectory embeddings (Decision Transformer).
        self.embed_state = nn.Linear(state_dim, d)
        self.embed_action = nn.Embedding(action_dim, d) if discrete else nn.Linear(action_dim, d)
        self.embed_timestep = nn.Embedding(cfg.max_timestep, d)
        self.embed_ln = nn.LayerNorm(d)
        if cfg.box_relative:  # ours: s_t relative to each box, added to the state token
            self.register_buffer("box_dim_index", torch.as_tensor(list(box_dims), dtype=torch.long), persistent=False)
            k_in = len(box_dims) + (1 if cfg.box_relative_z else 0)
            self.embed_box_rel = nn.Sequential(nn.Linear(k_in, d), nn.GELU(), nn.Linear(d, d))
        if cfg.box_hamming:  # ours, discrete states: s_t's Hamming distance to each box, added to the state token
            self.register_buffer("box_dim_index", torch.as_tensor(list(box_dims), dtype=torch.long), persistent=False)
            self.embed_box_hamming = nn.Embedding((cfg.box_hamming + 1) * (2 if cfg.box_relative_z else 1), d)
        if cfg.goal_relative:  # ours: s_t - g (normalised), added to the state token
            self.embed_goal_rel = nn.Sequential(nn.Linear(state_dim, d), nn.GELU(), nn.Linear(d, d))
        self.drop = nn.Dropout(cfg.dropout)

        self.blocks = nn.ModuleList(Block(cfg) for _ in range(cfg.n_layer))
        self.ln_f = nn.LayerNorm(d)
        # tanh for continuous actions; logits when discrete; with model.action_bins, logits per bin and dimension
        self.action_bins = 0 if discrete else int(cfg.action_bins)
        self.action_temperature = float(cfg.action_temperature)  # a rollout choice: Policy may change it
        self.action_head = nn.Linear(d, action_dim * max(self.action_bins, 1))
        self.k_head = nn.Linear(d, 1)  # avoid-awareness logit

        # GPT-2 initialisation; residual projections scaled by 1/sqrt(2 n_layer).
        self.apply(self._init_weights)
        nn.init.normal_(self.embed_e, std=0.02)
        for name, p in self.named_parameters():
            if name.endswith("c_proj.weight"):
                nn.init.normal_(p, std=0.02 / math.sqrt(2 * cfg.n_layer))

    @staticmethod
    def _init_weights(m):
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, std=0.02)

    @property
    def adelta(self) -> float:
        return self._adelta

    @adelta.setter
    def adelta(self, value: float) -> None:
        value = float(value)
        if not math.isfinite(value):
            raise ValueError(f"adelta must be a finite number, got {value}")
        self._adelta = value

    # -- normalisation -------------------------------------------------------------------------

    def set_normalizer(self, mean, std) -> None:
        """Dataset state statistics. Dimensions that never vary (std ~ 0) keep a scale of 1."""
        mean = torch.as_tensor(np.asarray(mean, dtype=np.float64)).reshape(-1)
        std = torch.as_tensor(np.asarray(std, dtype=np.float64)).reshape(-1)
        for name, t in (("mean", mean), ("std", std)):
            if t.shape != (self.state_dim,):
                raise ValueError(f"set_normalizer: {name} must have shape ({self.state_dim},), got {tuple(t.shape)}")
            if not torch.isfinite(t).all():
                raise ValueError(f"set_normalizer: {name} must be finite, got {t.tolist()}")
        if (std < 0).any():
            raise ValueError(f"set_normalizer: std must be >= 0, got {std.tolist()}")
        std = torch.where(std > 1e-6, std, torch.ones_like(std))
        self.state_mean.copy_(mean)
        self.state_std.copy_(std)

    def _normalize(self, x: torch.Tensor) -> torch.Tensor:
        """(..., d_s) raw states -> normalised, in the model's dtype."""
        return (x.to(self.state_mean.dtype) - self.state_mean) / self.state_std

    def _normalize_boxes(self, boxes: torch.Tensor) -> torch.Tensor:
        lower, upper = boxes.split(self.state_dim, dim=-1)
        return torch.cat([self._normalize(lower), self._normalize(upper)], dim=-1) * self.box_keep

    # -- input checks ---------------------------------------------------------------------------

    def _check_prompt(self, goal, boxes, box_mask, z) -> tuple[int, int]:
        if goal.ndim != 2 or goal.shape[1] != self.state_dim:
            raise ValueError(f"goal: expected shape (B, {self.state_dim}), got {tuple(goal.shape)}")
        B = goal.shape[0]
        if boxes.ndim != 3 or boxes.shape[0] != B or boxes.shape[2] != 2 * self.state_dim:
            raise ValueError(f"boxes: expected shape ({B}, N, {2 * self.state_dim}), got {tuple(boxes.shape)}")
        N = boxes.shape[1]
        if box_mask.shape != (B, N) or box_mask.dtype != torch.bool:
            raise ValueError(
                f"box_mask: expected a bool tensor of shape ({B}, {N}), got {box_mask.dtype} {tuple(box_mask.shape)}"
            )
        if z.shape != (B,):
            raise ValueError(f"z: expected shape ({B},), got {tuple(z.shape)}")
        if _check_values(z) and not ((z == 0) | (z == 1)).all():
            raise ValueError(f"z: the avoid success indicator must be 0 or 1, got {z.unique().tolist()}")
        return B, N

    def _check_timesteps(self, timesteps: torch.Tensor) -> None:
        if not _check_values(timesteps):
            return
        lo, hi = int(timesteps.min()), int(timesteps.max())
        if lo < 0 or hi >= self.cfg.max_timestep:
            raise ValueError(
                f"timesteps: must lie in [0, {self.cfg.max_timestep}) (model.max_timestep), got values in [{lo}, {hi}]"
            )

    def _check_actions(self, actions: torch.Tensor) -> None:
        if not self.discrete or not _check_values(actions):
            return
        lo, hi = int(actions.min()), int(actions.max())
        if lo < 0 or hi >= self.action_dim:
            raise ValueError(
                f"actions: discrete actions must lie in [0, {self.action_dim}), got values in [{lo}, {hi}]"
            )

    # -- embeddings -----------------------------------------------------------------------------

    def _embed_prompt(self, goal, boxes, box_mask, z):
        """-> tokens (B, P, d_h), key_valid (B, P) bool, with P = N + 5."""
        B, N = self._check_prompt(goal, boxes, box_mask, z)
        boxes = torch.where(box_mask[..., None], boxes, boxes.new_zeros(()))
        z_tok = self.embed_z(1 - z.long())[:, None]  # (B, 1, d)
        i_b = self.embed_i.weight[0].expand(B, 1, -1)
        i_g = self.embed_i.weight[1].expand(B, 1, -1)
        e = self.embed_e.expand(B, 1, -1)
        b_tok = self.embed_box(self._normalize_boxes(boxes))  # (B, N, d)
        g_tok = self.embed_goal(self._normalize(goal))[:, None]  # (B, 1, d)
        dtype = self.state_mean.dtype  # the residual stream stays in the model's dtype under autocast
        tokens = torch.cat([t.to(dtype) for t in (z_tok, i_b, b_tok, i_g, g_tok, e)], dim=1)
        valid = torch.ones(B, N + N_PROMPT_FIXED, dtype=torch.bool, device=goal.device)
        valid[:, 2 : 2 + N] = box_mask
        return tokens, valid

    def _embed_states(self, states, timesteps, boxes=None, box_mask=None, z=None, goal=None):
        """(B, T, d_s) raw states, (B, T) timesteps -> (B, T, d_h); with model.box_relative (box_hamming) also
        the prompt's boxes (B, N, 2 d_s) and box_mask (B, N), with model.goal_relative its goal (B, d_s)."""
        x = self.embed_state(self._normalize(states)) + self.embed_timestep(timesteps)
        if self.cfg.box_relative:
            x = x + self._box_relative(states, boxes, box_mask, z)
        if self.cfg.box_hamming:
            x = x + self._box_hamming(states, boxes, box_mask, z)
        if self.cfg.goal_relative:
            x = x + self.embed_goal_rel(self._normalize(states) - self._normalize(goal)[:, None])
        return self.embed_ln(x)

    # how far out (in half-widths, L-infinity) a box still adds to the state token
    BOX_REACH = 3.0

    def _box_relative(self, states, boxes, box_mask, z=None):
        """sum_j near_j * MLP(rel_j): rel_j (k,) = (s_t - centre_j) / half-width_j in the box dims,
        clipped to the reach; near_j = 1 - |rel_j|_inf / reach, clipped to [0, 1] (0 for a padded box)."""
        dt = self.state_mean.dtype
        idx = self.box_dim_index
        boxes = torch.where(box_mask[..., None], boxes.to(dt), boxes.new_zeros((), dtype=dt))  # padding may hold NaN
        lower, upper = boxes.split(self.state_dim, dim=-1)
        lo, hi = lower[..., idx], upper[..., idx]  # (B, N, k)
        centre, half = (lo + hi) / 2, ((hi - lo) / 2).clamp(min=1e-6)
        rel = (states.to(dt)[..., idx][:, :, None] - centre[:, None]) / half[:, None]  # (B, T, N, k)
        near = (1.0 - rel.abs().amax(-1) / self.BOX_REACH).clamp(0.0, 1.0) * box_mask[:, None].to(dt)
        inp = rel.clamp(-self.BOX_REACH, self.BOX_REACH)
        if self.cfg.box_relative_z:
            inp = torch.cat([inp, z.to(dt)[:, None, None, None].expand(*inp.shape[:-1], 1)], dim=-1)
        f = self.embed_box_rel(inp)  # (B, T, N, d)
        return (f * near[..., None]).sum(dim=2)

    def _box_hamming(self, states, boxes, box_mask, z=None):
        """sum_j near_j * E[h_j]: h_j the genes (box dims) in which s_t and box j's centre differ,
        near_j = h_j <= box_hamming and box j real; with box_relative_z the row also says z."""
        dt, idx, reach = self.state_mean.dtype, self.box_dim_index, self.cfg.box_hamming
        boxes = torch.where(box_mask[..., None], boxes.to(dt), boxes.new_zeros((), dtype=dt))  # padding may hold NaN
        lower, upper = boxes.split(self.state_dim, dim=-1)
        centre = ((lower + upper) / 2)[..., idx]  # (B, N, k)
        h = ((states.to(dt)[..., idx][:, :, None] - centre[:, None]).abs() > 0.5).sum(-1)  # (B, T, N)
        near = (h <= reach) & box_mask[:, None]
        row = h.clamp(max=reach)
        if self.cfg.box_relative_z:
            row = row + (reach + 1) * (1 - z.long())[:, None, None]
        return (self.embed_box_hamming(row) * near[..., None].to(dt)).sum(dim=2)

    def _embed_actions(self, actions, timesteps):
        """(B, T, d_a) float or (B, T) int actions, (B, T) timesteps -> (B, T, d_h)."""
        if self.discrete:
            a = self.embed_action(actions.long())
        else:
            a = self.embed_action(actions.to(self.state_mean.dtype))
        return self.embed_ln(a + self.embed_timestep(timesteps))

    def _heads(self, h):
        """Final-layer outputs at state tokens (..., d_h) -> action (tanh, logits, or from its bins), k
        logit, and with model.action_bins the bins' logits (..., d_a, N) (None otherwise)."""
        a, bin_logits = self.action_head(h), None
        if self.action_bins:
            bin_logits = a.unflatten(-1, (self.action_dim, self.action_bins)).float()
            a = self.bin_action(bin_logits).to(h.dtype)
        elif not self.discrete:
            a = torch.tanh(a)
        return a, self.k_head(h).squeeze(-1), bin_logits

    def bin_centres(self, like: torch.Tensor) -> torch.Tensor:
        n = self.action_bins
        return (torch.arange(n, device=like.device, dtype=torch.float32) * 2 + 1) / n - 1  # (N,) in (-1, 1)

    def bin_action(self, bin_logits: torch.Tensor) -> torch.Tensor:
        """(..., d_a, N) logits -> (..., d_a) action: the bin centres weighted by softmax(logits / T)."""
        p = torch.softmax(bin_logits / self.action_temperature, dim=-1)
        return (p * self.bin_centres(bin_logits)).sum(-1)

    def _run_blocks(self, x, bias, cache=None, return_attention=False, rows=None):
        """rows: the positions whose outputs are read. The last block computes only those rows (its
        keys and values still come from every token): in training the heads read the state tokens
        only, so the last block's query projection, attention output and MLP skip the prompt and
        action tokens: the same outputs, a training step 15% faster at the paper's fetch size on a CPU."""
        atts = []
        last = len(self.blocks) - 1
        for layer, block in enumerate(self.blocks):
            x, att = block(x, bias, cache, layer, return_attention, rows if layer == last else None)
            atts.append(att)
        return self.ln_f(x), (torch.stack(atts) if return_attention else None)  # att: (L, B, H, Q, K)

    # -- full forward (training) ----------------------------------------------------------------

    def forward(self, states, actions, timesteps, traj_mask, goal, boxes, box_mask, z, return_attention=False):
        """Right- or left-padded batches; padded steps and boxes are zeroed and never attended to.

        states (B, T, d_s), actions (B, T, d_a) float or (B, T) int, timesteps (B, T) int,
        traj_mask (B, T) bool, goal (B, d_s), boxes (B, N, 2 d_s), box_mask (B, N) bool, z (B,) int.
        Returns `action` (B, T, d_a) tanh or (B, T, n_actions) logits, `k_logit` (B, T), and with
        return_attention `attention` (L, B, H, S, S) and `tokens` (S labels), S = N + 5 + 2T.
        """
        if states.ndim != 3 or states.shape[2] != self.state_dim:
            raise ValueError(f"states: expected shape (B, T, {self.state_dim}), got {tuple(states.shape)}")
        B, T, _ = states.shape
        want_a = (B, T) if self.discrete else (B, T, self.action_dim)
        if tuple(actions.shape) != want_a:
            raise ValueError(f"actions: expected shape {want_a}, got {tuple(actions.shape)}")
        if timesteps.shape != (B, T):
            raise ValueError(f"timesteps: expected shape {(B, T)}, got {tuple(timesteps.shape)}")
        if traj_mask.shape != (B, T) or traj_mask.dtype != torch.bool:
            raise ValueError(
                f"traj_mask: expected a bool tensor of shape {(B, T)}, got {traj_mask.dtype} {tuple(traj_mask.shape)}"
            )

        # Padding may hold anything (even NaN): zero it so that no value leaks through a 0 weight.
        m = traj_mask
        states = torch.where(m[..., None], states, states.new_zeros(()))
        actions = torch.where(m if self.discrete else m[..., None], actions, actions.new_zeros(()))
        timesteps = torch.where(m, timesteps, 0)
        self._check_timesteps(timesteps)
        self._check_actions(actions)

        prompt, prompt_valid = self._embed_prompt(goal, boxes, box_mask, z)
        P = prompt.shape[1]
        s = self._embed_states(states, timesteps, boxes, box_mask, z, goal)
        a = self._embed_actions(actions, timesteps)
        traj = torch.stack([s, a], dim=2).reshape(B, 2 * T, -1)  # s_0, a_0, s_1, a_1, ...
        x = self.drop(torch.cat([prompt, traj.to(prompt.dtype)], dim=1))  # (B, S, d)
        key_valid = torch.cat([prompt_valid, m.repeat_interleave(2, dim=1)], dim=1)  # (B, S)
        bias = attention_bias(key_valid, P, 0, self.adelta)  # (B, 1, S, S)

        states_at = slice(P, None, 2)  # s_0, s_1, ...: the outputs the heads read
        if return_attention:  # every query's attention row is wanted, so every row is computed
            h, att = self._run_blocks(x, bias, return_attention=True)
            h = h[:, states_at]
        else:
            h, att = self._run_blocks(x, bias, rows=states_at)
        action, k_logit, bin_logits = self._heads(h)
        out = {"action": action, "k_logit": k_logit}
        if bin_logits is not None:
            out["action_logits"] = bin_logits
        if return_attention:
            out["attention"] = att
            out["tokens"] = token_labels(boxes.shape[1], P + 2 * T)
        return out

    FORWARD_KEYS = ("states", "actions", "timesteps", "traj_mask", "goal", "boxes", "box_mask", "z")

    def _tensors(self, batch: dict[str, Any]) -> dict[str, torch.Tensor]:
        dev = self.state_mean.device
        return {k: torch.as_tensor(v, device=dev) for k, v in batch.items()}

    @classmethod
    def forward_args(cls, batch: dict[str, Any]) -> dict[str, Any]:
        """The entries of a BatchSampler batch that forward() takes (not `k`, `traj`, ...)."""
        missing = [k for k in cls.FORWARD_KEYS if k not in batch]
        if missing:
            raise KeyError(f"batch lacks {missing}; forward needs {list(cls.FORWARD_KEYS)}")
        return {k: batch[k] for k in cls.FORWARD_KEYS}

    def forward_batch(self, batch: dict[str, Any], return_attention: bool = False):
        """forward() on a BatchSampler batch (numpy or torch); other entries (`k`, `traj`) are ignored."""
        b = self._tensors(self.forward_args(batch))
        b["traj_mask"], b["box_mask"] = b["traj_mask"].bool(), b["box_mask"].bool()
        return self(**b, return_attention=return_attention)

    def loss(
        self,
        out: dict[str, torch.Tensor],
        batch: dict[str, Any],
        alpha: float = 1.0,
        reduction: str = "trajectory",
        ahead_weight: float = 0.0,
    ):
        """L_action + alpha * L_avoid_awareness (appendix B.2), over real steps only.

        L_action: MSE (continuous, averaged over action dimensions) or cross-entropy (discrete);
        L_avoid_awareness: BCE of the k logit against k_t. Padded steps' targets are never read.

        reduction "trajectory" is the paper's (1/B) sum_i (1/T_i) sum_t: each trajectory weighs the
        same whatever its length. With random-prefix goals this matters: a 1-step prefix, whose action
        the goal nearly determines, would otherwise weigh 1/50 of a 50-step one. "step" averages over
        all real steps of the batch (DT's and MGPO's masked mean).
        ahead_weight (ours): steps with batch["ahead"] = 1 (a box lies on the straight way to the goal)
        weigh 1 + ahead_weight, so the few steps that show what to do about a box are not drowned.
        """
        b = self._tensors({k: batch[k] for k in ("actions", "traj_mask", "k")})
        m = b["traj_mask"].bool()
        zero = torch.zeros((), device=m.device)
        if reduction == "trajectory":
            w = m.float() / m.sum(dim=1, keepdim=True).clamp(min=1)  # (B, T): 1/T_i on real steps
            w = w / (m.any(dim=1).sum().clamp(min=1))
        elif reduction == "step":
            w = m.float() / m.sum().clamp(min=1)
        else:
            raise ValueError(f"loss reduction {reduction!r}; expected trajectory or step")
        if ahead_weight:
            w = w * (1.0 + ahead_weight * self._tensors({"ahead": batch["ahead"]})["ahead"].float())
        pred = out["action"]
        if self.discrete:
            target = torch.where(m, b["actions"], 0).long()
            per_step = F.cross_entropy(pred.flatten(0, 1).float(), target.flatten(), reduction="none").view(m.shape)
        elif self.action_bins:  # the bin each action fell in; cross-entropy averaged over action dimensions
            n = self.action_bins
            target = torch.where(m[..., None], b["actions"], 0).float()
            bins = ((target.clamp(-1, 1) + 1) / 2 * n).long().clamp(max=n - 1)  # (B, T, d_a)
            logits = out["action_logits"]
            per_step = F.cross_entropy(logits.flatten(0, 2), bins.flatten(), reduction="none").view(bins.shape).mean(-1)
        else:
            target = torch.where(m[..., None], b["actions"], 0).to(pred.dtype)
            per_step = (pred.float() - target.float()).pow(2).mean(dim=-1)
        action_loss = (torch.where(m, per_step, zero) * w).sum()
        k_target = torch.where(m, b["k"].float(), zero)
        bce = F.binary_cross_entropy_with_logits(out["k_logit"].float(), k_target, reduction="none")
        avoid_loss = (torch.where(m, bce, zero) * w).sum()
        total = action_loss + alpha * avoid_loss
        return total, {"action": action_loss.detach(), "avoid": avoid_loss.detach()}

    # -- incremental decoding (rollouts) --------------------------------------------------------

    # inference_mode, not no_grad: a rollout step is ~50 small ops, and skipping autograd's version
    # counters saves ~8% of Policy.act (benchmarks/NOTES.md); the cache's tensors are inference tensors,
    # so whatever writes into them does it in inference mode too (Policy.retarget)
    @torch.inference_mode()
    def start(self, goal, boxes, box_mask, z) -> KVCache:
        """Run the prompt tokens of B episodes; returns the cache that `step` continues."""
        tokens, valid = self._embed_prompt(goal, boxes, box_mask, z)
        B, P, _ = tokens.shape
        capacity = P + 2 * self.max_len
        cache = KVCache(
            n_boxes=boxes.shape[1],
            capacity=capacity,
            key_valid=torch.zeros(B, capacity, dtype=torch.bool, device=goal.device),
            keys=[None] * len(self.blocks),
            values=[None] * len(self.blocks),
            boxes=boxes,
            goal=goal,
            box_mask=box_mask,
            z=z,
        )
        self._decode(cache, tokens, valid, return_attention=False)
        return cache

    @torch.inference_mode()
    def step(self, cache: KVCache, state, timestep, prev_action=None, return_attention: bool = False):
        """Feed s_t (and a_{t-1} after the first step) of every episode; read the heads at s_t.

        state (B, d_s) raw, timestep (B,) int, prev_action (B, d_a) float or (B,) int: the action
        taken after the previous state (None on the first step, required after it).
        Returns `action` (B, d_a) tanh, or `logits` (B, n_actions) when discrete; `k` (B,) the
        probability that s_t lies outside every box; with return_attention `attention` (L, B, H, K),
        the new state token's attention over all K tokens so far, and their `tokens` labels.
        """
        B = cache.batch_size
        if state.shape != (B, self.state_dim):
            raise ValueError(f"state: expected shape ({B}, {self.state_dim}), got {tuple(state.shape)}")
        if timestep.shape != (B,):
            raise ValueError(f"timestep: expected shape ({B},), got {tuple(timestep.shape)}")
        self._check_timesteps(timestep)
        if cache.steps == 0:
            if prev_action is not None:
                raise ValueError("step: prev_action must be None on the first step (no action precedes s_0)")
        else:
            if prev_action is None:
                raise ValueError(f"step: prev_action is required after the first step (this is step {cache.steps})")
            want = (B,) if self.discrete else (B, self.action_dim)
            if tuple(prev_action.shape) != want:
                raise ValueError(f"prev_action: expected shape {want}, got {tuple(prev_action.shape)}")
            self._check_actions(prev_action)
        first_step = 0
        K = self.cfg.context_len
        if K:
            first_step = self._slide(cache, state, timestep, prev_action)
        if K and cache.steps >= K:  # the window is full: drop its tokens and feed the new window whole
            x = self._window_tokens(cache)
            cache.length = cache.n_prompt
            cache.key_valid[:, cache.n_prompt :] = False
        else:
            x = self._embed_states(
                state[:, None], timestep[:, None].long(), cache.boxes, cache.box_mask, cache.z, cache.goal
            )  # (B, 1, d)
            if cache.steps > 0:
                a_tok = self._embed_actions(prev_action[:, None], cache.last_timestep[:, None])
                x = torch.cat([a_tok, x], dim=1)  # (B, 2, d): a_{t-1}, s_t
        h, att = self._decode(cache, x, None, return_attention)
        cache.steps += 1
        cache.last_timestep = timestep.long()

        action, k_logit, bin_logits = self._heads(h[:, -1])
        out = {"logits" if self.discrete else "action": action, "k": torch.sigmoid(k_logit)}
        if bin_logits is not None:
            out["action_logits"] = bin_logits
        if return_attention:
            out["attention"] = att[:, :, :, -1]  # (L, B, H, K): the row of s_t
            out["tokens"] = token_labels(cache.n_boxes, cache.length, first_step)
        return out

    def _slide(self, cache: KVCache, state, timestep, prev_action) -> int:
        """Append this step to the cache's window of the last context_len steps; returns the window's
        first step. The prompt's keys and values never change (prompt tokens attend only to the
        prompt), so a slid window re-feeds its 2K - 1 trajectory tokens after the cached prompt: the
        same outputs as a full forward over the prompt and the window, which is what training sees."""
        w, K = cache.window, self.cfg.context_len
        last = lambda t, n: t[:, t.shape[1] - n :]  # noqa: E731  (the newest n entries)
        if not w:
            w.update(states=state[:, None], timesteps=timestep[:, None].long())
        else:
            w["states"] = last(torch.cat([w["states"], state[:, None]], dim=1), min(K, cache.steps + 1))
            w["timesteps"] = last(torch.cat([w["timesteps"], timestep[:, None].long()], dim=1), w["states"].shape[1])
            a = prev_action[:, None]
            w["actions"] = last(
                a if "actions" not in w else torch.cat([w["actions"], a], dim=1), w["states"].shape[1] - 1
            )
        return cache.steps + 1 - w["states"].shape[1]

    def _window_tokens(self, cache: KVCache) -> torch.Tensor:
        """(B, 2K - 1, d): s, a, ..., a, s of the window (the newest state last)."""
        w = cache.window
        s = self._embed_states(
            w["states"], w["timesteps"], cache.boxes, cache.box_mask, cache.z, cache.goal
        )  # (B, K, d)
        a = self._embed_actions(w["actions"], w["timesteps"][:, :-1])  # (B, K - 1, d)
        B, n, d = s.shape
        pairs = torch.stack([s[:, :-1], a], dim=2).reshape(B, 2 * (n - 1), d)
        return torch.cat([pairs, s[:, -1:]], dim=1)

    def _decode(self, cache: KVCache, x, valid, return_attention):
        """Append the new tokens x (B, q, d) (valid: (B, q) bool, None = all real) to the cache;
        returns their final-layer outputs and attention."""
        q = x.shape[1]
        cache.reserve(q)
        q_start = cache.length
        cache.key_valid[:, q_start : q_start + q] = True if valid is None else valid
        bias = attention_bias(cache.key_valid[:, : q_start + q], cache.n_prompt, q_start, self.adelta)
        h, att = self._run_blocks(self.drop(x), bias, cache, return_attention)
        cache.length += q
        return h, att


def _check_values(t: torch.Tensor) -> bool:
    """Whether to check a tensor's values (a range check reads them back to the host).

    Only on the CPU: on CUDA the read-back would stall the launch queue every step (the training
    batches and rollout inputs come from code that already guarantees the ranges); an index out of
    range there still fails, as a device-side assert. Never while torch.compile traces.
    """
    return t.numel() > 0 and t.device.type == "cpu" and not torch.compiler.is_compiling()
