# MazeObstacle sized for a 2-core CPU (about an hour): 2 layers, 2 heads, d_h 64 instead of 6/6/384,
# batch 16 instead of 32, peak lr 3e-4, and three state-token features that are ours (configs/maze.yaml
# keeps the paper's model). A maze episode is 300 steps (601 tokens with the prompt), so attention
# dominates the cost here. REPRODUCTION.md ("Maze goal-reaching") has each lever's curve.
run: {preset: maze-small}
env: {name: maze, n_avoid: 1}
data: {path: data/maze, steps: 1000000}
# MGPO's random-prefix goals, drawn afresh per batch (3,334 trajectories), with log-uniform lengths
# and the per-trajectory loss: with the 300-step trajectory's last state as the goal the action loss
# sat at the uniform-noise level for hundreds of steps.
relabel: {sampler: limited, w_max: 0.4, n_avoid_min: 1, n_avoid_max: 1, mode: per_batch, random_prefix: true,
          prefix_sampling: loguniform}
# goal_relative: s_t - g in every state token. Without it this model reached no more goals than the
# random walks do (a goal-conditioned MLP, which gets s_t and g side by side, reached most of them
# from the same data), so the limit was relating two tokens, not the data. box_relative and the
# constrained box token: what made the fetch policy read its box (the avoidance issue).
model: {n_layer: 2, n_head: 2, embed_dim: 64, dropout: 0.1, adelta: 1.0, max_timestep: 512,
        goal_relative: true, box_token: constrained, box_relative: true}
# 7,000 steps (37 minutes of one CPU thread here): SR levels off within the first few thousand steps
# and drifts down after them at this constant lr, so the paper's selection rule picks an early one.
train: {steps: 7000, batch_size: 16, lr: 3.0e-4, weight_decay: 1.0e-4, scheduler: lambdalr,
        warmup_steps: 200, ckpt_every: 1000, eval_episodes: 60}
