# MazeObstacle at paper scale: 6 layers, 6 heads, d_h 384, adelta 1, batch 32, linear warmup 1000.
run: {preset: maze}
env: {name: maze, n_avoid: 1}
data: {path: data/maze, steps: 1000000}
relabel: {sampler: limited, w_max: 0.4, n_avoid_min: 1, n_avoid_max: 1, mode: paired}
model: {n_layer: 6, n_head: 6, embed_dim: 384, dropout: 0.1, adelta: 1.0}
train: {steps: 50000, batch_size: 32, lr: 1.0e-4, weight_decay: 1.0e-4, scheduler: lambdalr,
        warmup_steps: 1000, ckpt_every: 500, eval_episodes: 60}
