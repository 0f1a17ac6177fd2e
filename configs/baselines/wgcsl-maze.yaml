# WGCSL on MazeObstacle, 1 circle (Table 2's in-distribution row), sized for one CPU thread: 20,000
# updates of 512 (Cao trains 200,000), a checkpoint every 2,000, each evaluated on 60 episodes.
# The state is the maze's 4 dims plus the circle's centre (6); retrain per count with env.n_avoid=N.
algo: wgcsl
run: {preset: wgcsl-maze}
env: {name: maze, n_avoid: 1}
data: {path: data/maze, obstacle_seed: 0}
wgcsl: {gamma: 0.98, hidden: 256, layers: 3, lr_actor: 5.0e-4, lr_critic: 5.0e-4, polyak: 0.95,
        adv_clip: 10.0, baw_max: 80.0, baw_delta: 0.15, baw_floor: 0.05}
train: {steps: 20000, batch_size: 512, ckpt_every: 2000, eval_episodes: 60, log_every: 200, threads: 1}
