# CardiogenesisCellReprogramming sized for a 2-core CPU (about an hour): a 3-layer, 128-wide model
# instead of the paper's 6/6/384, batch 64 instead of 128, 3,000 steps instead of 50,000, and a
# higher peak lr (3e-4) to make up for the short run. Goals are MGPO's random-prefix hindsight goals:
# with the whole 30-step trajectory's last state as the goal, the first actions carry almost no
# signal about it (the action loss stayed at ln 15 in a probe). Prefixes are drawn afresh for every
# batch (MGPO's subsample_trajectory), not once per trajectory: 2,000 trajectories give few distinct
# (state, goal) pairs otherwise, and a paired run with fixed prefixes stayed at SR 0.03 after 500 steps.
run: {preset: cardio-small}
env: {name: cardio, goal: fhf_bmp2}
data: {path: data/cardio, steps: 60000}
relabel: {sampler: limited, top_k_states: 20, state_margin: 0.001, n_avoid_min: 1, n_avoid_max: 1,
          mode: per_batch, random_prefix: true, min_prefix: 1}
model: {n_layer: 3, n_head: 4, embed_dim: 128, dropout: 0.1, adelta: 1.0, max_timestep: 64}
train: {steps: 3000, batch_size: 64, lr: 3.0e-4, weight_decay: 1.0e-4, scheduler: lambdalr,
        warmup_steps: 200, ckpt_every: 500, eval_episodes: 60}
