# FetchReachObstacle at paper scale (appendix B, Tables 3-4). 50k steps of batch 128: a GPU run.
run: {preset: fetch}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch, steps: 2000000}
relabel: {sampler: contour, w_max: 0.16, n_avoid_min: 1, n_avoid_max: 1, mode: paired}
model: {n_layer: 4, n_head: 4, embed_dim: 256, dropout: 0.1, adelta: 2.0}
train: {steps: 50000, batch_size: 128, lr: 1.0e-4, weight_decay: 1.0e-4, scheduler: cosine_warm_restarts,
        warmup_steps: 500, T_0: 1000, T_mult: 1, ckpt_every: 500, eval_episodes: 60}
