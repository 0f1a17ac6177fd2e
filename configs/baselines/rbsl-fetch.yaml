# RbSL on FetchReachObstacle, box width 0.16 (Table 1's in-distribution row), sized for one CPU
# thread: 6,000 steps of 512 at about 13 steps/s (each one goal update on the full data and one
# recovery update on its episodes with cost, most of them here: a random walk enters the box in 87 %
# of episodes; about 8 min; Cao trains 200,000), a checkpoint every 1,000, 60 episodes each. The state
# is Cao's 19 dims; retrain per width with env.box_width=W (only the cost knows it). Cao's values
# otherwise: 5e-4 everywhere, alpha 1 for random data, fixed recovery multiplier 10.
# switch_threshold is in discounted-cost units (the recovery cost critic's, 0..50), and Cao's 0.954 is
# kept because it was measured to fire here: after 2,000 steps on a 100k-step random fetch dataset
# (data/fetch-810k was still being collected) the recovery Qc at the goal actor's action is above it
# on 15 % of the data's states (it averages 0.9 at states inside the box) and on 3 % of 60 evaluation
# episodes' steps, where it cut MNC 0.43 -> 0.26 at SR 1.00 -> 0.95 (0.5 fired on 10 %: MNC 0.06,
# SR 0.87). The train lines' switch_rate watches it.
algo: rbsl
run: {preset: rbsl-fetch}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch-810k, obstacle_seed: 0}
rbsl: {gamma: 0.98, hidden: 256, layers: 3, lr_actor: 5.0e-4, lr_critic: 5.0e-4, polyak: 0.95,
       alpha: 1.0, adv_clip: 10.0, baw_max: 80.0, baw_delta: 0.15, baw_floor: 0.05,
       n_negatives: 10, neg_weight: 1.0, recovery_lambda: 10.0, recovery_updates: 1, switch_threshold: 0.954}
train: {steps: 6000, batch_size: 512, ckpt_every: 1000, eval_episodes: 60, log_every: 200, threads: 1}
