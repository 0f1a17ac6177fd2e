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
# path_fraction (ours): half of every batch are on-path prompts whose circle lies on the window's own way
# along the corridor (radt/data/on_path.py, route auto = corridor here): the only data that taught this
# model to go around a circle (REPRODUCTION.md, "a circle on the policy's own way"); fine-tuning a
# policy trained without them did not.
relabel: {sampler: limited, w_max: 0.4, n_avoid_min: 1, n_avoid_max: 1, mode: per_batch, random_prefix: true,
          prefix_sampling: loguniform, path_fraction: 0.5, path_w_min: 0.2, path_min_len: 10, path_max_len: 300}
# goal_relative: s_t - g in every state token. Without it this model reached no more goals than the
# random walks do (a goal-conditioned MLP, which gets s_t and g side by side, reached most of them
# from the same data), so the limit was relating two tokens, not the data. box_relative and the
# constrained box token: what made the fetch policy read its box (the avoidance issue).
model: {n_layer: 2, n_head: 2, embed_dim: 64, dropout: 0.1, adelta: 1.0, max_timestep: 512,
        goal_relative: true, box_token: constrained, box_relative: true}
# One cosine decay over 12,000 steps (44 minutes of one CPU thread here): with the on-path half, goals are
# reached late, as the lr falls (SR 0.58 at 8,000, 0.70 at 10,000-12,000 on eval seed 0). The shipped
# checkpoint is a second cycle from its last step (ours, the run maze-corridor-long2):
#   radt-lab train configs/maze-small.yaml train.init_from=recordings/<this run>/checkpoints/step-012000.pt \
#     train.lr=2e-4 train.T_0=8000 train.steps=8000
train: {steps: 12000, batch_size: 16, lr: 3.0e-4, weight_decay: 1.0e-4, scheduler: cosine_warm_restarts,
        T_0: 12000, warmup_steps: 200, ckpt_every: 1000, eval_episodes: 60}
