# MazeObstacle sized for a 2-core CPU (about an hour): 2 layers, 2 heads, d_h 64 instead of 6/6/384,
# batch 16 instead of 32, 2,000 steps instead of 50,000, peak lr 3e-4. A maze episode is 300 steps
# (601 tokens with the prompt), so attention dominates the cost here.
run: {preset: maze-small}
env: {name: maze, n_avoid: 1}
data: {path: data/maze, steps: 1000000}
# MGPO's random-prefix goals, drawn afresh per batch (3,334 trajectories), with log-uniform lengths
# and the per-trajectory loss (as fetch-small): with the 300-step trajectory's last state as the goal,
# the action loss sat at the uniform-noise level 1/3 for 700 steps, and uniform prefixes with the
# per-step mean reached SR 0.10 in 3,000 steps with a policy whose actions averaged 0.009.
relabel: {sampler: limited, w_max: 0.4, n_avoid_min: 1, n_avoid_max: 1, mode: per_batch, random_prefix: true,
          prefix_sampling: loguniform}
model: {n_layer: 2, n_head: 2, embed_dim: 64, dropout: 0.1, adelta: 1.0, max_timestep: 512}
# 2,000 steps: the shipped run was planned for 3,000 and stopped at 2,000, its SR falling since
# step 500 (0.20, 0.10, 0.10, 0.05); the selection rule picked step 500.
train: {steps: 2000, batch_size: 16, lr: 3.0e-4, weight_decay: 1.0e-4, scheduler: lambdalr,
        warmup_steps: 200, ckpt_every: 500, eval_episodes: 60}
