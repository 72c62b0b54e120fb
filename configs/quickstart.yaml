# README main job: NutAssemblySquare, low-dim observations, simulated operator, cpu preset.
# Warm start from 20 scripted demonstrations, then 3 rounds of deployment and learning under the
# paper's protocol (a round ends once its INTV frames reach a third of the demo frames); each policy
# trains 3000 steps (pi_2.. start from their predecessor) and is evaluated on 20 seeded episodes.
# About 13 minutes on a 2-core CPU (docs/benchmarks.md).
output_dir: outputs/rounds/quickstart
rounds: 3
method: sirius
protocol: parallel
env:
  task: NutAssemblySquare
  episode_length: 400
teleop:
  type: simulated
policy:
  type: bc_rnn
  preset: cpu
  # 1e-3 rather than the paper's 1e-4: the CPU budget allows a few thousand steps, not 500k.
  optimizer_lr: 0.001
warm_start:
  num_demos: 20
deployment:
  intv_fraction: 0.3333333333
  max_episodes: 40
memory:
  strategy: lfi
train:
  steps: 3000
  batch_size: 16
  save_freq: 1500
  log_freq: 500
eval:
  n_episodes: 20
  n_workers: 2
