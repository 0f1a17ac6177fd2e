# WGCSL on FetchReachObstacle, box width 0.16 (Table 1's in-distribution row), sized for one CPU
# thread: 20,000 updates of 512 (Cao trains 200,000), a checkpoint every 2,000, 60 episodes each.
# The state is Cao's 19 dims; retrain per width with env.box_width=W (only the cost knows it).
algo: wgcsl
run: {preset: wgcsl-fetch}
env: {name: fetch, box_width: 0.16}
data: {path: data/fetch-810k, obstacle_seed: 0}
wgcsl: {gamma: 0.98, hidden: 256, layers: 3, lr_actor: 5.0e-4, lr_critic: 5.0e-4, polyak: 0.95,
        adv_clip: 10.0, baw_max: 80.0, baw_delta: 0.15, baw_floor: 0.05}
train: {steps: 20000, batch_size: 512, ckpt_every: 2000, eval_episodes: 60, log_every: 200, threads: 1}
