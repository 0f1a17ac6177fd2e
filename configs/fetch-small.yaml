# FetchReachObstacle sized for a 2-core CPU: 2 layers, 1 head, d_h 64 (the paper's 64 * n_head)
# instead of 4/4/256; batch 64 instead of 128; peak lr 5e-4 instead of 1e-4; 810k steps of data (the
# first 810k of the paper's 2M, same seeds) instead of 2M. About 1.5 hours for 50,000 steps here.
# What is ours, not the paper's, and why (REPRODUCTION.md has the runs that decided each):
# - relabel.sampler=path: on-path prompts (radt/data/on_path.py): boxes drawn the way the evaluator
#   draws them, on each window's own start -> goal segment, z from the outcome, balanced against the
#   geometry. The paper's contour prompts never pose the evaluated task (a wide box across the path
#   with z = 1) and let z be read off the geometry (`relabel-stats --coverage`).
# - relabel.box_free_fraction: 30% of prompts carry no avoid token (MGPO's random prefixes, log-uniform
#   lengths from 1): "just reach the goal" is a prompt the model knows, and those short prefixes teach
#   the goal direction.
# - model.box_token=constrained: the box token sees only the box's x, y, z (its other bounds are the
#   state bounds for every box, many standard deviations out after normalisation).
# - model.box_relative: each state token also embeds where s_t lies relative to each box. Without it
#   the same recipe learned no gate in 4,000 steps (run fetch-path-F); with it the box repels.
# The per-trajectory loss mean, adelta 2 and the cosine schedule with warm restarts are the paper's.
run: {preset: fetch-small}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch-810k, steps: 810000}  # radt-lab collect fetch --steps 810000 --out data/fetch-810k
relabel: {sampler: path, w_max: 0.16, n_avoid_min: 1, n_avoid_max: 1, mode: paired, random_prefix: true,
          prefix_sampling: loguniform, box_free_fraction: 0.3}
model: {n_layer: 2, n_head: 1, embed_dim: 64, dropout: 0.1, adelta: 2.0, max_timestep: 64,
        box_token: constrained, box_relative: true}
train: {steps: 50000, batch_size: 64, lr: 5.0e-4, weight_decay: 1.0e-4, scheduler: cosine_warm_restarts,
        warmup_steps: 200, T_0: 1000, T_mult: 1, ckpt_every: 1000, eval_episodes: 60}
