# UNDERTRAINED regime: every policy trains 4000 steps at batch 16 (64k windows), far below the
# plateau of pi_1's learning curve (docs/benchmarks.md, "Learning curves"); kept as the first study
# of docs/results.md. configs/study_cpu_converged.yaml is the study in the converged regime.
# The study on this 2-core CPU (docs/study.md): NutAssemblySquare, low-dim, simulated operator, the
# README quickstart's rounds run as the base, 3 seeds x 3 rounds for Sirius, IWR, BC-RNN and IQL, then
# every ablation on seed 0 with fewer trials (the ablations were shrunk first, as the issue asks).
# Resumable: rerun the same command after a stop; --report_only reports on what has finished.
output_dir: outputs/study/study_cpu
seeds: [0, 1, 2]
methods: [sirius, iwr, bc, iql]
jobs: 2
base:
  rounds: 3
  protocol: rounds
  # What one stage gets with two stages side by side on the 2 cores (measured in the second sitting:
  # warm start 15 min, Sirius or IWR 48 min); only the banner's run-time estimate uses it.
  pace:
    env_steps_per_s: 23
    train_samples_per_s: 160  # 10 steps/s at batch 16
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
iql_policy:
  type: iql
  preset: cpu
  device: cpu
  # The same departure from the paper's 1e-4 as bc_rnn's, for the same 4000-step budget.
  optimizer_lr: 0.001
ablations:
  seed: 0
  n_episodes: 30
  save_freq: 1000
  memory:
    strategies: [lfi, mfi, fifo, filo, uniform]
    capacities: [0.15, 0.30]
  p_intv_steps: 5
  classes: [demo, intv, preintv]
  modes: [sampler, loss]
  reaction_frames: [5, 15, 40]
  reaction_preintv_frames: 15
  reaction_rounds: 1
# Assumed before the run (the quickstart's pi_1 was 0.28-0.30 on 50 trials; the seed sd is a guess
# that the report's per-seed values check).
pilot:
  success: 0.25
  seed_sd: 0.06
  power: 0.8
