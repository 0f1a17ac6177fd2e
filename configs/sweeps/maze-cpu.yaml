# A sweep sized for a 2-core CPU (planned at about an hour, not yet timed): 4 draws of a small space
# around configs/maze-small.yaml, each trial 10 minutes of training (train.max_minutes) on one core,
# two at a time, three checkpoint evaluations of 30 episodes each. ASHA stops the draws behind at the
# first checkpoint.
#   radt-lab sweep configs/sweeps/maze-cpu.yaml            # rerun the same command to resume
#   radt-lab runs compare maze-cpu                         # the trials ranked by the selection rule
base: configs/maze-small.yaml
overrides: [train.max_minutes=10, train.ckpt_every=600, train.steps=1800, train.eval_episodes=30]
num_samples: 4
seed: 0
max_concurrent: 2
resources: {cpu: 1, gpu: 0}
scheduler: {asha: {grace_period: 1, reduction_factor: 2}}
space:
  model.n_head: {choice: [1, 2]}
  model.embed_dim: {times: [64, model.n_head]}
  model.n_layer: {choice: [1, 2]}
  model.adelta: {choice: [0, 1, 2]}
  train.lr: {loguniform: [1.0e-4, 1.0e-3]}
  train.alpha: {loguniform: [0.1, 10.0]}
