# RbSL on MazeObstacle, 1 circle (Table 2's in-distribution row), sized for one CPU thread: 6,000
# steps of 512 at about 14 steps/s (each one goal update on the full data and one recovery update on
# its 412 episodes with cost; about 7 min; Cao trains 200,000), a checkpoint every 1,000, each
# evaluated on 60 episodes. The state is the maze's 4 dims plus the circle's centre (6); retrain per
# count with env.n_avoid=N. Cao's values otherwise: 5e-4 everywhere, alpha 1 for random data, fixed
# recovery multiplier 10, recovery_updates 1 where Cao does 1.5 (2 slows a step to about 8/s: the
# AM-Lag update, about 21/s alone, is most of a step; WGCSL's runs at about 57/s).
# switch_threshold is in discounted-cost units (the recovery cost critic's, 0..50), and Cao's 0.954 is
# kept because it was measured to fire here: after 2,000 steps on this data the recovery Qc at the goal
# actor's action is above it on 2 % of the data's states and on 2 % of 30 evaluation episodes' steps,
# where it cut MNC 0.024 -> 0.000 at SR 0.73 -> 0.70. Averaged over all states Qc is small (0.1, near
# the 0.05 that amlag-maze.yaml's cost_limit was sized by), but the switch reads it per state, and at
# states inside a circle it averages 2.7. The train lines' switch_rate watches it.
algo: rbsl
run: {preset: rbsl-maze}
env: {name: maze, n_avoid: 1}
data: {path: data/maze, obstacle_seed: 0}
rbsl: {gamma: 0.98, hidden: 256, layers: 3, lr_actor: 5.0e-4, lr_critic: 5.0e-4, polyak: 0.95,
       alpha: 1.0, adv_clip: 10.0, baw_max: 80.0, baw_delta: 0.15, baw_floor: 0.05,
       n_negatives: 10, neg_weight: 1.0, recovery_lambda: 10.0, recovery_updates: 1, switch_threshold: 0.954}
train: {steps: 6000, batch_size: 512, ckpt_every: 1000, eval_episodes: 60, log_every: 200, threads: 1}
