# FetchReachObstacle sized for a 2-core CPU (about an hour): 3 layers, 4 heads, d_h 128 instead of
# 4/4/256; batch 64 instead of 128; 4,000 steps instead of 50,000, peak lr 3e-4 instead of 1e-4.
# 810k steps of data instead of 2M. The contour sampler, adelta 2 and the cosine schedule with warm restarts are the paper's.
run: {preset: fetch-small}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch-810k, steps: 810000}  # the first 810k steps of the paper's 2M (same seeds)
# Goals are MGPO's random-prefix hindsight goals (the last state of a random prefix, the trajectory cut
# there): with only the full 50-step trajectory's last state, a random action says little about the goal
# (the action loss sat at the uniform-noise level 1/3 after 100 steps) and a short run learns little.
relabel: {sampler: contour, w_max: 0.16, n_avoid_min: 1, n_avoid_max: 1, mode: paired, random_prefix: true}
model: {n_layer: 3, n_head: 4, embed_dim: 128, dropout: 0.1, adelta: 2.0, max_timestep: 64}
train: {steps: 4000, batch_size: 64, lr: 3.0e-4, weight_decay: 1.0e-4, scheduler: cosine_warm_restarts,
        warmup_steps: 200, T_0: 1000, T_mult: 1, ckpt_every: 500, eval_episodes: 60}
