# CardiogenesisCellReprogramming at paper scale: 6/6/384, adelta 1, batch 128, linear warmup 1000.
run: {preset: cardio}
env: {name: cardio, goal: fhf_bmp2}
data: {path: data/cardio, steps: 60000}
relabel: {sampler: limited, top_k_states: 20, state_margin: 0.001, n_avoid_min: 1, n_avoid_max: 1,
          mode: paired, random_prefix: true}
model: {n_layer: 6, n_head: 6, embed_dim: 384, dropout: 0.1, adelta: 1.0, max_timestep: 64}
train: {steps: 50000, batch_size: 128, lr: 1.0e-4, weight_decay: 1.0e-4, scheduler: lambdalr,
        warmup_steps: 1000, ckpt_every: 500, eval_episodes: 60}
