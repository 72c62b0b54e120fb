# Tiny end-to-end run used by the test suite: Lift, low-dim, a few episodes and training steps.
output_dir: outputs/rounds/lift_tiny
rounds: 2
method: sirius
protocol: rounds
env:
  task: Lift
  episode_length: 120
teleop:
  type: simulated
policy:
  type: bc_rnn
  preset: cpu
  rnn_hidden_dim: 64
  rnn_num_layers: 1
warm_start:
  num_demos: 3
deployment:
  intv_fraction: null
  num_episodes: 2
memory:
  capacity: 4
  strategy: lfi
train:
  steps: 30
  batch_size: 8
  save_freq: 30
  log_freq: 10
eval:
  n_episodes: 2
  n_workers: 1
rerun: true
