# FetchReachObstacle sized for a 2-core CPU (about an hour): 2 layers, 1 head, d_h 64 (the paper's
# 64 * n_head) instead of 4/4/256; batch 64 instead of 128; 2,500 steps instead of 50,000, peak lr 5e-4
# instead of 1e-4. Random actions carry a weak signal (a linear probe of a_t on g - s_t explains only
# about 9% of the action variance), so here many small steps beat fewer large ones: a 3-layer,
# 128-wide model ran at 1.4 s/step on this shared CPU and had not moved off the noise floor by step 600.
# 810k steps of data instead of 2M. The contour sampler, adelta 2 and the cosine schedule with warm restarts are the paper's.
run: {preset: fetch-small}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch-810k, steps: 810000}  # the first 810k steps of the paper's 2M (same seeds)
# Goals are MGPO's random-prefix hindsight goals (the last state of a random prefix, the trajectory cut
# there): with only the full 50-step trajectory's last state, a random action says little about the goal
# (the action loss sat at the uniform-noise level 1/3 after 100 steps) and a short run learns little.
# Prefix lengths are log-uniform (P(l) ~ 1/l) and the loss is the paper's per-trajectory mean, so the
# short prefixes, whose actions the goal nearly determines, carry weight: with uniform prefixes and a
# per-step mean, a 2x64 model had learned no goal direction after 3,000 steps (SR 0.05).
relabel: {sampler: contour, w_max: 0.16, n_avoid_min: 1, n_avoid_max: 1, mode: paired, random_prefix: true,
          prefix_sampling: loguniform}
model: {n_layer: 2, n_head: 1, embed_dim: 64, dropout: 0.1, adelta: 2.0, max_timestep: 64}
# 2,500 steps: the shipped run was planned for 6,000 and stopped at 2,500, since from step 1,500 on the
# box token began to attract the policy (SR 1.0 at step 1,000, 0.15 at 2,500; see REPRODUCTION.md).
train: {steps: 2500, batch_size: 64, lr: 5.0e-4, weight_decay: 1.0e-4, scheduler: cosine_warm_restarts,
        warmup_steps: 200, T_0: 1000, T_mult: 1, ckpt_every: 500, eval_episodes: 60}
