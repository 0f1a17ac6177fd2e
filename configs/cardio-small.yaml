# CardiogenesisCellReprogramming sized for one CPU thread: a 3-layer, 128-wide model instead of the
# paper's 6/6/384, batch 64 instead of 128, and a higher peak lr (3e-4) for the shorter run; 8,000 steps
# fill about 90 minutes of one thread (train.threads=1: ~0.65 s a step, as the paper's-sampler recipe
# before it, measured side by side; ~30 s more to build the data's transition graph and on-path pool).
# Goals are MGPO's random-prefix hindsight goals: with the whole 30-step trajectory's last state as
# the goal, the first actions carry almost no signal about it (the action loss stayed at ln 15 in a
# probe). Prefixes are drawn afresh for every batch (MGPO's subsample_trajectory), not once per
# trajectory: 2,000 trajectories give few distinct (state, goal) pairs otherwise, and a paired run
# with fixed prefixes stayed at SR 0.03 after 500 steps.
# What is ours, not the paper's, and why (issue #25: with the paper's limited sampler alone the
# shipped policy visited its avoid state almost as often with the avoid token as without, and z = 1
# and z = 0 gave the same MNC):
# - relabel.path_fraction 0.5: half of every batch is on-path prompts (radt/data/on_path_discrete.py):
#   the avoid state is one the data's own ways from the window's start to its goal pass through (a
#   shortest path of the data's transition graph that the window went around: z = 1; or a state the
#   window visits: z = 0), balanced per state so z cannot be read from the state. That is the task the
#   protocol poses; the limited sampler's top-20 states mostly say "was a frequent state hit".
# - relabel.box_free_fraction 0.2: a fifth of every batch carries no avoid token, the goal-only prompt
#   the protocol rolls out first (per_batch never posed it). The other 30% stay the paper's limited
#   sampler (Alg. 2, top 20 states).
# - model.box_hamming 3: each state token also embeds its Hamming distance to the avoid state (0..3
#   genes; farther adds nothing), as box_relative lets fetch's state tokens see the box: attention
#   alone must otherwise compare 15 bits of s_t with 15 bits of a prompt token.
run: {preset: cardio-small}
env: {name: cardio, goal: fhf_bmp2}
data: {path: data/cardio, steps: 60000}
relabel: {sampler: limited, top_k_states: 20, state_margin: 0.001, n_avoid_min: 1, n_avoid_max: 1,
          mode: per_batch, random_prefix: true, min_prefix: 1, path_fraction: 0.5, box_free_fraction: 0.2}
model: {n_layer: 3, n_head: 4, embed_dim: 128, dropout: 0.1, adelta: 1.0, max_timestep: 64, box_hamming: 3}
train: {steps: 8000, batch_size: 64, lr: 3.0e-4, weight_decay: 1.0e-4, scheduler: lambdalr,
        warmup_steps: 200, ckpt_every: 500, eval_episodes: 60}
