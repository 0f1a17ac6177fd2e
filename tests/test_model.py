"""radt.model: shapes, masks, causality, attention boosting, the KV cache, the loss, learning."""

from __future__ import annotations

import math

import pytest
import torch

from radt.config import ConfigError, ModelConfig
from radt.model import RADT, attention_bias, token_labels

D_S = 3  # state size of the synthetic task
N_BOX = 3


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny(discrete=False, adelta=2.0, n_layer=2, max_len=4, seed=0):
    """A tiny model whose outputs react strongly to its inputs.

    GPT-2's 0.02 initialisation makes outputs nearly constant, which would let a broken mask pass an
    `allclose`; weights of std 0.3 make every token matter.
    """
    return tiny_with(D_S, 4 if discrete else 2, discrete, seed=seed, max_len=max_len, n_layer=n_layer, adelta=adelta)


def tiny_with(state_dim, action_dim, discrete, seed=0, max_len=3, box_dims=None, **model):
    """tiny()'s model with the ModelConfig keys given (2 layers, 2 heads, 16 wide unless said)."""
    torch.manual_seed(seed)
    cfg = ModelConfig(**{"n_layer": 2, "n_head": 2, "embed_dim": 16, "dropout": 0.0, "max_timestep": 64, **model})
    m = RADT(cfg, state_dim, action_dim, discrete, max_len=max_len, box_dims=box_dims)
    with torch.no_grad():
        for p in m.parameters():
            p.normal_(0, 0.3)
    return m.eval()


def make_batch(model, B=3, T=6, seed=1):
    g = torch.Generator().manual_seed(seed)
    states = torch.randn(B, T, D_S, generator=g)
    if model.discrete:
        actions = torch.randint(0, model.action_dim, (B, T), generator=g)
    else:
        actions = torch.rand(B, T, model.action_dim, generator=g) * 2 - 1
    lower = torch.randn(B, N_BOX, D_S, generator=g)
    return {
        "states": states,
        "actions": actions,
        "timesteps": torch.arange(T).expand(B, T).clone(),
        "traj_mask": torch.ones(B, T, dtype=torch.bool),
        "goal": torch.randn(B, D_S, generator=g),
        "boxes": torch.cat([lower, lower + torch.rand(B, N_BOX, D_S, generator=g)], dim=-1),
        "box_mask": torch.tensor([[True, True, False], [True, False, False], [True, True, True]])[:B],
        "z": torch.tensor([1, 0, 1])[:B],
        "k": (torch.rand(B, T, generator=g) > 0.5).float(),
    }


def run(model, batch, **kw):
    return model.forward_batch(batch, **kw)


# -- shapes and labels ---------------------------------------------------------------------------


@pytest.mark.parametrize("discrete", [False, True])
def test_forward_shapes_and_token_labels(discrete):
    m = tiny(discrete)
    b = make_batch(m, B=3, T=5)
    out = run(m, b, return_attention=True)
    n_act = 4 if discrete else 2
    assert out["action"].shape == (3, 5, n_act)
    assert out["k_logit"].shape == (3, 5)
    S = N_BOX + 5 + 2 * 5
    assert out["attention"].shape == (2, 3, 2, S, S)
    assert out["tokens"][:8] == ["z", "i_b", "box[0]", "box[1]", "box[2]", "i_g", "goal", "e"]
    assert out["tokens"][8:12] == ["s_0", "a_0", "s_1", "a_1"] and out["tokens"][-1] == "a_4"
    assert torch.allclose(out["attention"].sum(-1), torch.ones(()), atol=1e-5)
    if not discrete:
        assert out["action"].abs().max() <= 1.0  # tanh


def test_token_labels_prefix():
    assert token_labels(0, 7) == ["z", "i_b", "i_g", "goal", "e", "s_0", "a_0"]
    assert token_labels(1, 7)[-1] == "s_0"


def test_return_attention_matches_fused_path():
    m = tiny()
    b = make_batch(m)
    fused, explicit = run(m, b), run(m, b, return_attention=True)
    assert torch.allclose(fused["action"], explicit["action"], atol=1e-5)
    assert torch.allclose(fused["k_logit"], explicit["k_logit"], atol=1e-5)


@pytest.mark.parametrize("n_layer", [1, 3])
def test_last_block_on_state_rows_only_gives_the_same_outputs_and_gradients(n_layer):
    # training reads the state tokens only, so the last block computes just those rows; the rows it
    # skips must not change what is read, forward or backward
    m = tiny(n_layer=n_layer)
    x = torch.randn(3, 4 + N_BOX + 5, 16, requires_grad=True)
    valid = torch.ones(3, x.shape[1], dtype=torch.bool)
    valid[1, 3] = False  # a padded box
    bias = attention_bias(valid, N_BOX + 5, 0, m.adelta)
    rows = slice(N_BOX + 5, None, 2)
    full, _ = m._run_blocks(x, bias)
    (g_full,) = torch.autograd.grad(full[:, rows].square().sum(), x)
    pruned, _ = m._run_blocks(x, bias, rows=rows)
    (g_pruned,) = torch.autograd.grad(pruned.square().sum(), x)
    assert pruned.shape == full[:, rows].shape
    assert torch.allclose(pruned, full[:, rows], atol=1e-6)
    assert torch.allclose(g_pruned, g_full, atol=1e-5)


def test_no_boxes_and_all_boxes_masked_give_finite_outputs():
    m = tiny()
    b = make_batch(m)
    b0 = dict(b, boxes=b["boxes"][:, :0], box_mask=b["box_mask"][:, :0])
    out0 = run(m, b0, return_attention=True)
    assert out0["tokens"][:5] == ["z", "i_b", "i_g", "goal", "e"]
    bm = dict(b, box_mask=torch.zeros_like(b["box_mask"]))
    out_masked = run(m, bm)
    assert torch.isfinite(out0["action"]).all() and torch.isfinite(out_masked["action"]).all()
    # all boxes masked = no boxes at all, up to where the box tokens sit (no positional embedding)
    assert torch.allclose(out0["action"], out_masked["action"], atol=1e-5)


# -- masks ---------------------------------------------------------------------------------------


def test_padded_boxes_get_zero_attention_and_their_values_change_nothing():
    m = tiny()
    b = make_batch(m)
    out = run(m, b, return_attention=True)
    att = out["attention"]  # (L, B, H, Q, K)
    for i in range(3):
        for j in range(N_BOX):
            col = att[:, i, :, :, 2 + j]
            if b["box_mask"][i, j]:
                assert col[:, :, 2 + j :].max() > 0  # a real box is attended to
            else:
                assert col.abs().max() == 0.0
    garbage = b["boxes"].clone()
    garbage[~b["box_mask"]] = torch.tensor(float("nan"))
    out2 = run(m, dict(b, boxes=garbage), return_attention=True)
    assert torch.equal(out["action"], out2["action"]) and torch.equal(out["k_logit"], out2["k_logit"])
    # ... while a real box's values do matter
    moved = b["boxes"].clone()
    moved[0, 0] += 1.0
    out3 = run(m, dict(b, boxes=moved), return_attention=True)
    assert not torch.allclose(out3["action"][0], out["action"][0], atol=1e-3)


def test_padded_steps_are_not_attended_to_and_do_not_change_real_outputs():
    m = tiny()
    b = make_batch(m, T=6)
    mask = torch.ones(3, 6, dtype=torch.bool)
    mask[0, 4:] = False  # right padding
    mask[1, :2] = False  # left padding works too: padding is masked as a key, not only by causality
    b["traj_mask"] = mask
    out = run(m, b, return_attention=True)
    P = N_BOX + 5
    att = out["attention"]
    for i, t in [(0, 4), (0, 5), (1, 0), (1, 1)]:
        assert att[:, i, :, :, P + 2 * t].abs().max() == 0.0  # s_t
        assert att[:, i, :, :, P + 2 * t + 1].abs().max() == 0.0  # a_t
    garbage = dict(b)
    garbage["states"] = b["states"].masked_fill(~mask[..., None], float("nan"))
    garbage["actions"] = b["actions"].masked_fill(~mask[..., None], 1e6)
    garbage["timesteps"] = b["timesteps"].masked_fill(~mask, 10_000)  # out of range: never read
    out2 = run(m, garbage, return_attention=True)
    assert torch.isfinite(out2["action"]).all()
    assert torch.equal(out["action"][mask], out2["action"][mask])
    assert torch.equal(out["k_logit"][mask], out2["k_logit"][mask])


# -- causality -----------------------------------------------------------------------------------


@pytest.mark.parametrize("discrete", [False, True])
def test_causality_later_tokens_never_change_earlier_outputs(discrete):
    m = tiny(discrete)
    b = make_batch(m, T=6)
    base = run(m, b)
    t = 3
    s = b["states"].clone()
    s[:, t] += 2.0
    out = run(m, dict(b, states=s))
    assert torch.equal(out["action"][:, :t], base["action"][:, :t])
    assert not torch.allclose(out["action"][:, t], base["action"][:, t], atol=1e-3)  # s_t feeds a_t
    a = b["actions"].clone()
    if discrete:
        a[:, t] = (a[:, t] + 1) % m.action_dim
    else:
        a[:, t] = -a[:, t]
    out = run(m, dict(b, actions=a))
    assert torch.equal(out["action"][:, : t + 1], base["action"][:, : t + 1])  # a_t is after s_t
    assert torch.equal(out["k_logit"][:, : t + 1], base["k_logit"][:, : t + 1])
    assert not torch.allclose(out["action"][:, t + 1], base["action"][:, t + 1], atol=1e-3)


def test_prompt_conditions_every_step():
    m = tiny()
    b = make_batch(m)
    base = run(m, b)
    for key, new in [("goal", b["goal"] + 1.0), ("z", 1 - b["z"])]:
        out = run(m, dict(b, **{key: new}))
        assert not torch.allclose(out["action"][:, 0], base["action"][:, 0], atol=1e-3), key


# -- attention boosting --------------------------------------------------------------------------


def test_attention_bias_white_box():
    key_valid = torch.tensor([[True, True, False, True, True, True, True, True]])  # P = 6, box 1 padded
    bias = attention_bias(key_valid, n_prompt=6, q_start=0, adelta=2.5)[0, 0]  # (8, 8)
    for q in range(8):
        for k in range(8):
            if k > q or not key_valid[0, k]:
                assert bias[q, k] == float("-inf")
            elif k < 6:
                assert bias[q, k] == 2.5  # prompt key
            else:
                assert bias[q, k] == 0.0  # trajectory key
    # a cached step's rows are the full bias's last rows
    step = attention_bias(key_valid, n_prompt=6, q_start=6, adelta=2.5)[0, 0]
    assert torch.equal(step, bias[6:])


def test_adelta_moves_attention_mass_onto_prompt_keys():
    b = None
    mass = {}
    for adelta in (0.0, 4.0):
        m = tiny(adelta=adelta)  # same seed: same weights
        b = b or make_batch(m)
        att = run(m, b, return_attention=True)["attention"]
        P = N_BOX + 5
        traj_queries = att[:, :, :, P:, :]  # trajectory tokens as queries
        mass[adelta] = traj_queries[..., :P].sum(-1)  # (L, B, H, 2T)
    # In layer 0 the logits are the same apart from the boost, so every row moves towards the prompt.
    assert (mass[4.0][0] > mass[0.0][0]).all()
    # Exactly as softmax predicts: odds(prompt) grow by e^adelta.
    odds = lambda p: p / (1 - p)  # noqa: E731
    ratio = odds(mass[4.0][0][..., 1:]) / odds(mass[0.0][0][..., 1:])
    assert torch.allclose(ratio, torch.full_like(ratio, math.exp(4.0)), rtol=1e-3)


def test_adelta_changes_nothing_inside_the_prompt():
    b = None
    outs = []
    for adelta in (0.0, 3.0):
        m = tiny(adelta=adelta)
        b = b or make_batch(m)
        outs.append(run(m, b, return_attention=True)["attention"][:, :, :, : N_BOX + 5])
    assert torch.allclose(outs[0], outs[1], atol=1e-6)


# -- KV cache ------------------------------------------------------------------------------------


def rollout_with_cache(m, b, return_attention=True):
    cache = m.start(b["goal"], b["boxes"], b["box_mask"], b["z"])
    outs = []
    for t in range(b["states"].shape[1]):
        prev = None if t == 0 else b["actions"][:, t - 1]
        outs.append(m.step(cache, b["states"][:, t], b["timesteps"][:, t], prev, return_attention=return_attention))
    return cache, outs


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_cache_equals_full_forward(discrete, dtype):
    m = tiny(discrete, adelta=2.0, max_len=3).to(dtype)  # 7 steps > max_len: the cache grows
    b = make_batch(m, T=7)
    full = run(m, b, return_attention=True)
    _, outs = rollout_with_cache(m, b)
    atol = 1e-5 if dtype == torch.float32 else 1e-10
    P = N_BOX + 5
    for t, o in enumerate(outs):
        assert o["logits" if discrete else "action"].dtype == dtype
        assert torch.allclose(o["logits" if discrete else "action"], full["action"][:, t], atol=atol)
        assert torch.allclose(o["k"], torch.sigmoid(full["k_logit"][:, t]), atol=atol)
        q = P + 2 * t
        assert o["attention"].shape == (2, 3, 2, q + 1)
        assert torch.allclose(o["attention"], full["attention"][:, :, :, q, : q + 1], atol=atol)
        assert o["tokens"] == full["tokens"][: q + 1]


def test_cache_uses_the_current_adelta():
    m = tiny(adelta=0.0)
    b = make_batch(m, T=3)
    m.adelta = 3.0
    full = run(m, b)
    _, outs = rollout_with_cache(m, b, return_attention=False)
    assert torch.allclose(outs[-1]["action"], full["action"][:, -1], atol=1e-5)


def test_step_argument_errors():
    m = tiny()
    b = make_batch(m)
    cache = m.start(b["goal"], b["boxes"], b["box_mask"], b["z"])
    with pytest.raises(ValueError, match="prev_action must be None"):
        m.step(cache, b["states"][:, 0], b["timesteps"][:, 0], b["actions"][:, 0])
    m.step(cache, b["states"][:, 0], b["timesteps"][:, 0])
    with pytest.raises(ValueError, match="prev_action is required"):
        m.step(cache, b["states"][:, 1], b["timesteps"][:, 1])
    with pytest.raises(ValueError, match=r"state: expected shape \(3, 3\)"):
        m.step(cache, b["states"][:2, 1], b["timesteps"][:, 1], b["actions"][:, 0])
    with pytest.raises(ValueError, match=r"timesteps: must lie in \[0, 64\)"):
        m.step(cache, b["states"][:, 1], torch.full((3,), 64), b["actions"][:, 0])


# -- input checks and normalisation -------------------------------------------------------------


def test_bad_inputs_name_the_value():
    m = tiny()
    b = make_batch(m)
    with pytest.raises(ValueError, match=r"goal: expected shape \(B, 3\)"):
        run(m, dict(b, goal=b["goal"][:, :2]))
    with pytest.raises(ValueError, match=r"boxes: expected shape \(3, N, 6\)"):
        run(m, dict(b, boxes=b["boxes"][..., :4]))
    with pytest.raises(ValueError, match="z: the avoid success indicator must be 0 or 1"):
        run(m, dict(b, z=torch.tensor([1, 2, 0])))
    with pytest.raises(ValueError, match=r"timesteps: must lie in \[0, 64\)"):
        run(m, dict(b, timesteps=b["timesteps"] + 60))
    with pytest.raises(ValueError, match="actions: expected shape"):
        run(m, dict(b, actions=b["actions"][..., :1]))
    md = tiny(discrete=True)
    with pytest.raises(ValueError, match=r"discrete actions must lie in \[0, 4\)"):
        run(md, dict(make_batch(md), actions=torch.full((3, 6), 4)))
    with pytest.raises(ValueError, match="max_timestep"):
        RADT(ModelConfig(max_timestep=10), D_S, 2, False, max_len=11)


def test_normaliser_applies_to_states_goals_and_both_box_corners():
    m = tiny()
    b = make_batch(m)
    mean, std = torch.tensor([1.0, -2.0, 0.5]), torch.tensor([2.0, 0.5, 3.0])
    ref = run(m, b)  # identity normaliser on the (already normalised) batch
    m.set_normalizer(mean.numpy(), std.numpy())
    assert torch.equal(m.state_dict()["state_mean"], mean) and torch.equal(m.state_dict()["state_std"], std)
    raw = dict(
        b,
        states=b["states"] * std + mean,
        goal=b["goal"] * std + mean,
        boxes=b["boxes"] * torch.cat([std, std]) + torch.cat([mean, mean]),
    )
    out = run(m, raw)
    assert torch.allclose(out["action"], ref["action"], atol=1e-5)
    assert torch.allclose(out["k_logit"], ref["k_logit"], atol=1e-5)
    m.set_normalizer([0.0, 0.0, 0.0], [1.0, 0.0, 1.0])  # a constant dimension keeps scale 1
    assert m.state_std.tolist() == [1.0, 1.0, 1.0]
    with pytest.raises(ValueError, match=r"mean must have shape \(3,\)"):
        m.set_normalizer([0.0, 0.0], [1.0, 1.0, 1.0])


# -- loss ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("discrete", [False, True])
def test_loss_ignores_padded_steps(discrete):
    m = tiny(discrete)
    b = make_batch(m, T=6)
    mask = torch.ones(3, 6, dtype=torch.bool)
    mask[0, 3:] = False
    mask[2, 5:] = False
    b["traj_mask"] = mask
    out = run(m, b)
    total, parts = m.loss(out, b, alpha=0.5)
    assert torch.allclose(total, parts["action"] + 0.5 * parts["avoid"])
    changed = dict(b)
    changed["k"] = torch.where(mask, b["k"], 1 - b["k"])
    if discrete:
        changed["actions"] = torch.where(mask, b["actions"], (b["actions"] + 1) % 4)
    else:
        changed["actions"] = torch.where(mask[..., None], b["actions"], torch.full_like(b["actions"], float("nan")))
    total2, parts2 = m.loss(out, changed, alpha=0.5)  # same predictions, other padded targets
    assert torch.equal(total, total2)
    # a real step's target does count
    real = dict(b, k=b["k"].clone())
    real["k"][0, 0] = 1 - real["k"][0, 0]
    assert not torch.allclose(m.loss(out, real)[1]["avoid"], parts["avoid"])
    # recompute both reductions by hand for the avoid part: "step" is the mean over real steps,
    # "trajectory" (the paper's 1/B sum_i 1/T_i sum_t) the mean over trajectories of their own means
    bce = torch.nn.functional.binary_cross_entropy_with_logits(out["k_logit"], b["k"], reduction="none")
    assert torch.allclose(m.loss(out, b, reduction="step")[1]["avoid"], bce[mask].mean())
    per_row = torch.stack([bce[i][mask[i]].mean() for i in range(len(mask)) if mask[i].any()])
    assert torch.allclose(parts["avoid"], per_row.mean())
    assert not torch.allclose(per_row.mean(), bce[mask].mean())  # the two differ on ragged rows


@pytest.mark.parametrize("discrete", [False, True])
def test_a_few_optimiser_steps_reduce_the_loss(discrete):
    torch.manual_seed(0)
    cfg = ModelConfig(n_layer=2, n_head=2, embed_dim=32, dropout=0.1, adelta=1.0, max_timestep=16)
    m = RADT(cfg, D_S, 4 if discrete else 2, discrete, max_len=8).train()
    b = make_batch(m, B=3, T=8, seed=3)
    b["traj_mask"][1, 5:] = False
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        total, _ = m.loss(run(m, b), b)
        opt.zero_grad()
        total.backward()
        opt.step()
        losses.append(total.item())
    assert losses[-1] < 0.5 * losses[0], losses


def test_forward_batch_takes_numpy_and_ignores_sampler_extras():
    m = tiny()
    b = make_batch(m)
    ref = run(m, b)
    np_batch = {k: v.numpy() for k, v in b.items()}
    np_batch["traj"] = torch.arange(3).numpy()  # BatchSampler's dataset row index
    out = m.forward_batch(np_batch)
    assert torch.equal(out["action"], ref["action"])
    assert set(RADT.forward_args(np_batch)) == set(RADT.FORWARD_KEYS)
    with pytest.raises(KeyError, match="batch lacks \\['z'\\]"):
        RADT.forward_args({k: v for k, v in np_batch.items() if k != "z"})


@pytest.mark.parametrize("discrete", [False, True])
def test_bf16_autocast_follows_the_fp32_model(discrete):
    """What the trainer does on CUDA (bf16 autocast), here on the CPU: dtypes line up, values stay close."""
    m = tiny(discrete)
    b = make_batch(m)
    ref = run(m, b)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = run(m, b)
        total, _ = m.loss(out, b)
        _, outs = rollout_with_cache(m, b, return_attention=True)
    total.backward()
    assert total.dtype == torch.float32 and torch.isfinite(total)
    assert torch.allclose(out["action"].float(), ref["action"], atol=0.05)
    last = outs[-1]["logits" if discrete else "action"].float()
    assert torch.allclose(last, ref["action"][:, -1], atol=0.05)
    assert outs[-1]["attention"].dtype == torch.float32


def test_prompt_embeddings_follow_appendix_b1():
    """E_z row 0 is z = 1's one-hot [1, 0]; E_i row 0 is i_b, row 1 i_g; boxes and goal are plain
    matrices (no bias), so a zero (normalised) goal embeds to the zero vector."""
    m = tiny()
    assert m.embed_box.bias is None and m.embed_goal.bias is None
    assert m.embed_box.weight.shape == (16, 2 * D_S) and m.embed_goal.weight.shape == (16, D_S)
    b = make_batch(m)  # z = [1, 0, 1]
    base = run(m, b)
    with torch.no_grad():
        m.embed_z.weight[0] += torch.randn(16)  # only the z = 1 rows may change (not a constant: LN removes it)
    out = run(m, b)
    changed = ~torch.isclose(out["action"], base["action"], atol=1e-6).all(-1).all(-1)
    assert changed.tolist() == [True, False, True]
    tokens, valid = m._embed_prompt(
        torch.zeros(1, D_S),
        torch.zeros(1, 0, 2 * D_S),
        torch.zeros(1, 0, dtype=torch.bool),
        torch.ones(1, dtype=torch.long),
    )
    assert tokens.shape == (1, 5, 16) and valid.all()
    assert torch.equal(tokens[0, 1], m.embed_i.weight[0]) and torch.equal(tokens[0, 2], m.embed_i.weight[1])
    assert torch.equal(tokens[0, 3], torch.zeros(16)) and torch.equal(tokens[0, 4], m.embed_e)


# -- ours: the constrained box token and the box-ahead weight ------------------------------------


def test_constrained_box_token_ignores_the_free_dimensions():
    torch.manual_seed(0)
    cfg = ModelConfig(n_layer=2, n_head=2, embed_dim=16, dropout=0.0, max_timestep=64, box_token="constrained")
    m = RADT(cfg, D_S, 2, False, max_len=4, box_dims=(0, 1))
    with torch.no_grad():
        for p in m.parameters():
            p.normal_(0, 0.3)
    m.eval()
    b = make_batch(m)
    moved = dict(b, boxes=b["boxes"].clone())
    moved["boxes"][..., 2] -= 5.0  # the lower and upper bound of the free dimension 2
    moved["boxes"][..., D_S + 2] += 5.0
    assert torch.allclose(run(m, b)["action"], run(m, moved)["action"])
    moved["boxes"][..., 0] -= 0.5  # a constrained bound does count
    assert not torch.allclose(run(m, b)["action"], run(m, moved)["action"])
    # the paper's token reads every bound
    full = tiny()
    assert not torch.allclose(run(full, b)["action"], run(full, dict(b, boxes=moved["boxes"]))["action"])
    with pytest.raises(ValueError, match="box_dims"):
        RADT(cfg, D_S, 2, False, max_len=4)


def test_box_ahead_weight_weighs_the_marked_steps():
    m = tiny()
    b = make_batch(m)
    out = run(m, b)
    ahead = torch.zeros_like(b["k"])
    base, _ = m.loss(out, dict(b, ahead=ahead), ahead_weight=3.0)
    assert torch.allclose(base, m.loss(out, b)[0])  # nothing marked: the paper's loss
    ahead[0, :2] = 1.0
    heavier, parts = m.loss(out, dict(b, ahead=ahead), ahead_weight=3.0)
    per_step = (out["action"] - b["actions"]).pow(2).mean(-1)
    bce = torch.nn.functional.binary_cross_entropy_with_logits(out["k_logit"], b["k"], reduction="none")
    extra = 3.0 * (per_step[0, :2] + bce[0, :2]).sum() / b["traj_mask"][0].sum() / 3  # 1/T_i, 1/B
    assert torch.allclose(heavier, base + extra, atol=1e-6)


def tiny_relative(seed=0, max_len=3, with_z=False, goal_relative=False):
    return tiny_with(
        D_S,
        2,
        False,
        seed,
        max_len,
        box_dims=(0, 1),
        box_relative=True,
        box_relative_z=with_z,
        goal_relative=goal_relative,
    )


@pytest.mark.parametrize("with_z", [False, True])
def test_box_relative_cache_equals_full_forward(with_z):
    m = tiny_relative(with_z=with_z)
    b = make_batch(m, T=7)
    b["boxes"][1, 1:] = float("nan")  # padded boxes may hold anything
    full = run(m, b)
    _, outs = rollout_with_cache(m, b, return_attention=False)
    for t, o in enumerate(outs):
        assert torch.allclose(o["action"], full["action"][:, t], atol=1e-5)


def test_box_relative_reads_the_state_against_the_box_and_ignores_far_boxes():
    m = tiny_relative()
    b = make_batch(m, T=4)
    lo, hi = b["boxes"][:, 0, :D_S], b["boxes"][:, 0, D_S:]
    b["states"] = ((lo + hi) / 2)[:, None] + 0.1 * (hi - lo)[:, None] * torch.randn(3, 4, D_S)  # near box 0
    one = dict(b, box_mask=torch.tensor([[True, False, False]] * 3))
    base = run(m, one)["action"]
    # the box-relative part moves with the state inside the box's reach
    assert not torch.allclose(
        m._box_relative(b["states"], b["boxes"], one["box_mask"]),
        m._box_relative(b["states"] + 0.05, b["boxes"], one["box_mask"]),
    )
    # a second box far from every state adds nothing to the state tokens
    far = b["boxes"].clone()
    far[:, 1, :D_S], far[:, 1, D_S:] = 100.0, 100.5
    two = dict(b, boxes=far, box_mask=torch.tensor([[True, True, False]] * 3))
    rel1 = m._box_relative(b["states"], b["boxes"], one["box_mask"])
    rel2 = m._box_relative(b["states"], far, two["box_mask"])
    assert torch.allclose(rel1, rel2)
    assert base.shape == run(m, two)["action"].shape


def test_box_relative_z_lets_z_change_the_state_tokens():
    m = tiny_relative(with_z=True)
    b = make_batch(m, T=4)
    lo, hi = b["boxes"][:, 0, :D_S], b["boxes"][:, 0, D_S:]
    b["states"] = ((lo + hi) / 2)[:, None] + 0.1 * (hi - lo)[:, None] * torch.randn(3, 4, D_S)
    one = torch.ones(3, dtype=torch.long)
    assert not torch.allclose(
        m._box_relative(b["states"], b["boxes"], b["box_mask"], one),
        m._box_relative(b["states"], b["boxes"], b["box_mask"], 0 * one),
    )


# -- context window (model.context_len, ours) -----------------------------------------------------


def window_batch(b, lo, hi):
    """The steps lo..hi-1 of a batch as a batch of its own (the same prompt, absolute timesteps)."""
    w = dict(b)
    for key in ("states", "actions", "timesteps", "traj_mask", "k"):
        w[key] = b[key][:, lo:hi]
    return w


@pytest.mark.parametrize("discrete", [False, True])
@pytest.mark.parametrize("K", [1, 3])
def test_sliding_window_step_equals_a_full_forward_over_the_window(discrete, K):
    m = tiny(discrete, max_len=3)
    m.cfg.context_len = K
    b = make_batch(m, T=8)
    _, outs = rollout_with_cache(m, b)
    P = N_BOX + 5
    head = "logits" if discrete else "action"
    for t, o in enumerate(outs):
        lo = max(0, t + 1 - K)
        ref = run(m, window_batch(b, lo, t + 1), return_attention=True)
        assert torch.allclose(o[head], ref["action"][:, -1], atol=1e-5)
        assert torch.allclose(o["k"], torch.sigmoid(ref["k_logit"][:, -1]), atol=1e-5)
        q = P + 2 * (t - lo)
        assert torch.allclose(o["attention"], ref["attention"][:, :, :, q, : q + 1], atol=1e-5)
        assert o["tokens"][P:] == [x for s in range(lo, t + 1) for x in (f"s_{s}", f"a_{s}")][: q + 1 - P]
    # and the window matters: the whole-history cache gives other actions once the window slides
    m.cfg.context_len = 0
    _, whole = rollout_with_cache(m, b)
    assert not torch.allclose(outs[-1][head], whole[-1][head], atol=1e-4)


@pytest.mark.parametrize("K", [0, 2])
def test_goal_relative_cache_and_window_equal_full_forward_and_read_the_goal(K):
    m = tiny_relative(goal_relative=True)
    m.cfg.context_len = K
    b = make_batch(m, T=6)
    _, outs = rollout_with_cache(m, b, return_attention=False)
    for t, o in enumerate(outs):
        lo = max(0, t + 1 - K) if K else 0
        assert torch.allclose(o["action"], run(m, window_batch(b, lo, t + 1))["action"][:, -1], atol=1e-5)
    # the goal reaches the state tokens directly: with the goal token's embedding zeroed the actions
    # still follow the goal, and no longer once the s_t - g part is zeroed too
    with torch.no_grad():
        m.embed_goal.weight.zero_()
    moved = dict(b, goal=b["goal"] + 1.0)
    assert not torch.allclose(run(m, b)["action"], run(m, moved)["action"], atol=1e-4)
    with torch.no_grad():
        m.embed_goal_rel[-1].weight.zero_(), m.embed_goal_rel[-1].bias.zero_()
    assert torch.allclose(run(m, b)["action"], run(m, moved)["action"], atol=1e-6)


# -- box_hamming (discrete states) -----------------------------------------------------------------

N_GENES = 8


def tiny_hamming(reach=2, with_z=False, seed=0, max_len=3):
    return tiny_with(
        N_GENES, 5, True, seed, max_len, box_dims=tuple(range(N_GENES)), box_hamming=reach, box_relative_z=with_z
    )


def gene_batch(B=3, T=7, seed=1, margin=0.001):
    """Binary states; box j of row b is a state box [c +- margin] around c = s_0 with j + 1 genes flipped
    at step 0 (and some steps walk onto the centre)."""
    g = torch.Generator().manual_seed(seed)
    states = torch.randint(0, 2, (B, T, N_GENES), generator=g).float()
    centres = states[:, :1].repeat(1, N_BOX, 1)
    for j in range(N_BOX):
        centres[:, j, : j + 1] = 1 - centres[:, j, : j + 1]
    states[:, 3] = centres[:, 0]
    return {
        "states": states,
        "actions": torch.randint(0, 5, (B, T), generator=g),
        "timesteps": torch.arange(T).expand(B, T).clone(),
        "traj_mask": torch.ones(B, T, dtype=torch.bool),
        "goal": torch.randint(0, 2, (B, N_GENES), generator=g).float(),
        "boxes": torch.cat([centres - margin, centres + margin], dim=-1),
        "box_mask": torch.tensor([[True, True, False], [True, False, False], [True, True, True]])[:B],
        "z": torch.tensor([1, 0, 1])[:B],
        "k": (torch.rand(B, T, generator=g) > 0.5).float(),
    }


@pytest.mark.parametrize("with_z", [False, True])
def test_box_hamming_cache_equals_full_forward(with_z):
    m = tiny_hamming(with_z=with_z)
    b = gene_batch()
    b["boxes"][1, 1:] = float("nan")  # padded boxes may hold anything
    full = run(m, b)
    _, outs = rollout_with_cache(m, b, return_attention=False)
    for t, o in enumerate(outs):
        assert torch.allclose(o["logits"], full["action"][:, t], atol=1e-5)
        assert torch.allclose(o["k"], torch.sigmoid(full["k_logit"][:, t]), atol=1e-5)


def test_box_hamming_embeds_the_distance_and_nothing_beyond_the_reach():
    m = tiny_hamming(reach=2)
    b = gene_batch(B=1)
    states, boxes = b["states"], b["boxes"]
    one = torch.tensor([[True, False, False]])
    table = m.embed_box_hamming.weight
    centre = (boxes[0, 0, :N_GENES] + boxes[0, 0, N_GENES:]) / 2
    for k in range(N_GENES + 1):  # s_t k genes from box 0's centre
        s = centre.clone()
        s[:k] = 1 - s[:k]
        f = m._box_hamming(s.expand(1, 1, N_GENES), boxes, one)[0, 0]
        assert torch.allclose(f, table[k] if k <= 2 else torch.zeros_like(f))
    # boxes sum; a box farther than the reach and a padded box add nothing
    far = boxes.clone()
    c = 1 - states[0, 0]  # every gene differs from s_0
    far[0, 2] = torch.cat([c - 0.001, c + 0.001])
    both = m._box_hamming(states[:, :1], far, torch.tensor([[True, True, True]]))
    assert torch.allclose(both[0, 0], table[1] + table[2])  # boxes 0, 1: 1 and 2 genes from s_0
    assert torch.allclose(m._box_hamming(states[:, :1], far, torch.tensor([[True, False, False]]))[0, 0], table[1])


def test_box_hamming_z_lets_z_change_the_state_tokens_and_needs_discrete_states():
    m = tiny_hamming(with_z=True)
    b = gene_batch()
    one = torch.ones(3, dtype=torch.long)
    assert not torch.allclose(
        m._box_hamming(b["states"], b["boxes"], b["box_mask"], one),
        m._box_hamming(b["states"], b["boxes"], b["box_mask"], 0 * one),
    )
    with pytest.raises(ValueError, match="box_hamming"):
        RADT(ModelConfig(n_layer=1, n_head=2, embed_dim=16, box_hamming=2), D_S, 2, False, max_len=3, box_dims=(0, 1))


# -- action_bins (continuous actions classified per dimension) ------------------------------------


def tiny_binned(bins=5, temperature=1.0, seed=0, max_len=3):
    return tiny_with(D_S, 2, False, seed, max_len, action_bins=bins, action_temperature=temperature)


def test_binned_action_is_the_temperature_weighted_bin_centres_and_the_cache_agrees():
    m = tiny_binned(bins=5)
    b = make_batch(m, T=7)
    full = run(m, b)
    logits = full["action_logits"]
    assert logits.shape == (3, 7, 2, 5)
    centres = torch.tensor([-0.8, -0.4, 0.0, 0.4, 0.8])
    assert torch.allclose(full["action"], (torch.softmax(logits, -1) * centres).sum(-1), atol=1e-6)
    _, outs = rollout_with_cache(m, b, return_attention=False)
    for t, o in enumerate(outs):
        assert torch.allclose(o["action"], full["action"][:, t], atol=1e-5)
    # a low temperature moves the action to the most likely bin's centre; the logits stay the same
    m.action_temperature = 1e-4
    cold = run(m, b)
    assert torch.allclose(cold["action_logits"], logits)
    assert torch.allclose(cold["action"], centres[logits.argmax(-1)], atol=1e-4)


def test_binned_loss_is_the_cross_entropy_of_each_actions_bin():
    m = tiny_binned(bins=4)
    b = make_batch(m, B=2, T=3)
    b["actions"] = torch.tensor([[[-1.0, 1.0], [-0.49, 0.51], [0.0, 0.2]], [[0.99, -0.6], [0.3, 0.3], [-0.2, -0.8]]])
    out = run(m, b)
    _, parts = m.loss(out, b, alpha=0.0, reduction="step")
    bins = torch.tensor([[[0, 3], [1, 3], [2, 2]], [[3, 0], [2, 2], [1, 0]]])  # 4 bins over [-1, 1]
    want = torch.nn.functional.cross_entropy(out["action_logits"].reshape(-1, 4), bins.reshape(-1))
    assert torch.allclose(parts["action"], want, atol=1e-6)


def test_binned_head_learns_the_mode_that_the_mean_hides():
    """Actions uniform on [-1, 1] but for a 20% tilt to the top bin: the MSE head's mean stays near 0.1,
    the binned head's cold action goes to the top bin (the pace the maze policy lacked)."""
    torch.manual_seed(0)
    cfg = ModelConfig(n_layer=1, n_head=2, embed_dim=16, dropout=0.0, max_timestep=16, action_bins=5)
    m = RADT(cfg, D_S, 1, False, max_len=8).train()
    b = make_batch(m, B=3, T=8, seed=2)
    b = {**b, **{k: b[k].repeat(22, *[1] * (b[k].dim() - 1))[:64] for k in b}}  # 64 rows
    g = torch.Generator().manual_seed(3)
    a = torch.rand(64, 8, 1, generator=g) * 2 - 1
    a = torch.where(torch.rand(64, 8, 1, generator=g) < 0.2, torch.full_like(a, 0.9), a)
    b["actions"] = a
    opt = torch.optim.AdamW(m.parameters(), lr=3e-3)
    for _ in range(60):
        total, _ = m.loss(run(m, b), b, alpha=0.0)
        opt.zero_grad()
        total.backward()
        opt.step()
    m.eval()
    mean = run(m, b)["action"].mean().item()
    m.action_temperature = 0.05
    cold = run(m, b)["action"].mean().item()
    assert abs(mean - a.mean().item()) < 0.1, (mean, a.mean().item())
    assert cold > 0.5 and cold > 3 * mean, (cold, mean)


@pytest.mark.parametrize("bad", [1, -2, 2.5, True])
def test_action_bins_refuses_what_is_not_a_bin_count(bad):
    with pytest.raises(ConfigError, match="model.action_bins"):
        ModelConfig(action_bins=bad).check()
    with pytest.raises(ConfigError, match="model.action_temperature"):
        ModelConfig(action_bins=5, action_temperature=0).check()
