# AM-Lag on MazeObstacle, 1 circle (Table 2's in-distribution row), sized for one CPU thread: 6,000
# updates of 512 at about 19 updates/s (5-6 min; Cao trains 200,000), a checkpoint every 1,000, each
# evaluated on 60 episodes. The state is the maze's 4 dims plus the circle's centre (6); retrain per
# count with env.n_avoid=N. cost_limit is in discounted-cost units (the cost critic's): our random
# data is inside a circle on 1.3 % of steps, and the unconstrained actor's Qc averages about 0.05 over
# the data's states, so a limit of 0.02 binds; lambda_lr is sized so lambda can reach ~10 (Cao's fixed
# multiplier) within the run.
algo: amlag
run: {preset: amlag-maze}
env: {name: maze, n_avoid: 1}
data: {path: data/maze, obstacle_seed: 0}
amlag: {gamma: 0.98, hidden: 256, layers: 3, lr_actor: 1.0e-3, lr_critic: 1.0e-3, polyak: 0.95,
        n_negatives: 10, neg_weight: 1.0, cost_limit: 0.02, lambda_init: 1.0, lambda_lr: 0.05, lambda_max: 100.0}
train: {steps: 6000, batch_size: 512, ckpt_every: 1000, eval_episodes: 60, log_every: 200, threads: 1}
