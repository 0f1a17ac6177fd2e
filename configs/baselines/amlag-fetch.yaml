# AM-Lag on FetchReachObstacle, box width 0.16 (Table 1's in-distribution row), sized for one CPU
# thread: 6,000 updates of 512 at about 20 updates/s (5-6 min; Cao trains 200,000), a checkpoint every
# 1,000, 60 episodes each. The state is Cao's 19 dims; retrain per width with env.box_width=W (only
# the cost knows it). cost_limit is in discounted-cost units: our random data is inside the box on
# 22 % of steps and the unconstrained cost critic reads about 0.5 at the actor's action early on, so
# 0.2 binds. (Cao's q_thres 3.18 was for an impassable box that the data never enters; untuned here.)
algo: amlag
run: {preset: amlag-fetch}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch-810k, obstacle_seed: 0}
amlag: {gamma: 0.98, hidden: 256, layers: 3, lr_actor: 1.0e-3, lr_critic: 1.0e-3, polyak: 0.95,
        n_negatives: 10, neg_weight: 1.0, cost_limit: 0.2, lambda_init: 1.0, lambda_lr: 0.05, lambda_max: 100.0}
train: {steps: 6000, batch_size: 512, ckpt_every: 1000, eval_episodes: 60, log_every: 200, threads: 1}
