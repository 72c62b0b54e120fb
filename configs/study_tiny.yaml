# Tiny study used by the test suite: Lift, low-dim, two seeds, one round, a few trials per policy.
# It runs every stage kind (warm start, the four methods, every ablation) in a few minutes.
output_dir: outputs/study/study_tiny
seeds: [0, 1]
methods: [sirius, iwr, bc, iql]
jobs: 2
base:
  rounds: 1
  env:
    task: Lift
    episode_length: 120
  teleop:
    type: simulated
    # With the default 60-frame reserve a 120-frame horizon is "time short" from frame 0 and the
    # operator does everything; with 20 the policy acts first, so the rounds hold ROBOT frames too.
    time_reserve_frames: 20
  policy:
    type: bc_rnn
    preset: cpu
    rnn_hidden_dim: 32
    rnn_num_layers: 1
    seq_length: 5
  warm_start:
    num_demos: 3
  deployment:
    intv_fraction: null
    num_episodes: 2
  train:
    steps: 20
    batch_size: 8
    save_freq: 20
    log_freq: 10
  eval:
    n_episodes: 3
    n_workers: 1
iql_policy:
  type: iql
  hidden_dims: [32, 32]
ablations:
  n_episodes: 2
  save_freq: 10
  memory:
    strategies: [lfi, fifo]
    capacities: [0.5]
  p_intv_steps: 2
  classes: [intv]
  reaction_frames: [5]
