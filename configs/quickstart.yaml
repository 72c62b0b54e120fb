# README main job: NutAssemblySquare, low-dim observations, simulated operator, cpu preset.
# Warm start from 30 scripted demonstrations, then 3 rounds under the protocol of the paper's
# experiments: round r is deployed with pi_r until its INTV frames reach a third of the demo frames,
# then pi_(r+1) is trained from scratch on the memory. Failed team episodes are dropped and counted.
# Every policy trains 4000 steps and is evaluated alone on 50 seeded trials.
# Settings chosen from warm-start figures only (docs/benchmarks.md, "warm-start calibration"):
# 30 demos gave pi_1 0.28 (2000 steps) and 0.30 (4000 steps) on 50 trials; 50 demos gave 0.10 / 0.16.
output_dir: outputs/rounds/quickstart
rounds: 3
method: sirius
protocol: rounds
env:
  task: NutAssemblySquare
  episode_length: 400
teleop:
  type: simulated
policy:
  type: bc_rnn
  preset: cpu
  device: cpu
  # 1e-3 rather than the paper's 1e-4: the CPU budget allows a few thousand steps, not 500k.
  optimizer_lr: 0.001
warm_start:
  num_demos: 30
deployment:
  intv_fraction: 0.3333333333
  max_episodes: 60
memory:
  strategy: lfi
train:
  steps: 4000
  batch_size: 16
  save_freq: 2000
  log_freq: 1000
eval:
  checkpoints: last
  n_episodes: 50
  n_workers: 2
