# README main job: NutAssemblySquare, low-dim observations, simulated operator, cpu preset.
# Warm start from 30 scripted demonstrations, then 2 rounds under the protocol of the paper's
# experiments: round r is deployed with pi_r until its INTV frames reach a third of the demo frames,
# then pi_(r+1) is trained from scratch on the memory. Failed team episodes are dropped and counted.
# Every policy trains 4000 steps at batch 64 and is evaluated alone on 50 seeded trials.
# Settings chosen from warm-start and round-1 figures only (docs/benchmarks.md, "Sixth session"):
# batch 64 gave pi_1 0.30 on 50 trials (batch 16: 0.20); at batch 64 a policy trains in about 6 min
# on this 2-core CPU, so 2 rounds, not 3, keep the job near 30 minutes.
output_dir: outputs/rounds/quickstart
rounds: 2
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
  # 64 rather than 16: four times the samples per policy put pi_1 of 30 demos at 0.30-0.32 on 50
  # trials, where batch 16 gave 0.08-0.20 (docs/benchmarks.md, "Fifth session").
  batch_size: 64
  save_freq: 2000
  log_freq: 1000
# Under the round protocol nothing runs beside training, so it may use both cores of a 2-core CPU
# (the evaluation workers take one thread each).
torch_threads: 2
eval:
  checkpoints: last
  n_episodes: 50
  n_workers: 2
# The banner's run-time estimate at this config's batch (64) and threads (2), from the quickstart
# measured on a fresh clone of 2466ff4 (docs/benchmarks.md, "Rounds: quickstart"): 768 k training
# windows in 830 s, and 414 s of recording and evaluation, which the estimate counts as 165 episodes
# of 200 frames (30 demos, half of deployment.max_episodes per round, 3 x 50 trials on 2 workers).
pace:
  env_steps_per_s: 80
  train_samples_per_s: 925
