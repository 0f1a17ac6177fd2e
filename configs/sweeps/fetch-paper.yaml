# The paper's random search for FetchReachObstacle (appendix B, Tables 3-4), on configs/fetch.yaml:
# 50k steps of batch up to 256 per trial, so a GPU per trial (resources.gpu: 0.5 puts two on one GPU).
# The paper gives no sample count; 20 draws. `radt-lab sweep configs/sweeps/fetch-paper.yaml`
base: configs/fetch.yaml
num_samples: 20
seed: 0
max_concurrent: 0
resources: {cpu: 4, gpu: 1}
space:
  # Table 3: the model
  model.n_head: {choice: [1, 3, 4, 6, 12]}
  model.n_layer: {choice: [3, 6, 12]}
  model.embed_dim: {times: [64, model.n_head]}  # fixed to 64 * n_head
  model.adelta: {choice: [0, 1, 2, 3]}
  model.dropout: 0.1
  # Table 4: training
  train.batch_size: {choice: [32, 64, 128, 256]}
  train.lr: {choice: [1.0e-4, 1.0e-5]}
  train.scheduler: {choice: [cosine_warm_restarts, lambdalr]}
  train.warmup_steps: {choice: [500, 1000]}
  train.T_0: 1000
  train.T_mult: 1
  train.weight_decay: 1.0e-4
  train.alpha: {loguniform: [0.1, 10.0]}
