# The study at the paper's sizes, for a machine with a GPU (not run here; a test builds every stage as a
# dry run): Nut Assembly with two 84x84 cameras and proprioception, the BC-RNN paper preset, 50 demos,
# 500k training steps, 3 seeds, every checkpoint evaluated with the best three on 100 trials.
output_dir: outputs/study/study_paper
seeds: [0, 1, 2]
methods: [sirius, iwr, bc, iql]
jobs: 1
base:
  rounds: 3
  protocol: rounds
  env:
    task: NutAssemblySquare
    episode_length: 400
    cameras: [agentview, robot0_eye_in_hand]
    image_size: 84
  teleop:
    type: simulated
  policy:
    type: bc_rnn
    preset: paper
    device: cuda
  warm_start:
    num_demos: 50
  deployment:
    intv_fraction: 0.3333333333
    max_episodes: 400
  memory:
    strategy: lfi
  train:
    steps: 500000
    batch_size: 16
    num_workers: 4
    save_freq: 25000
    log_freq: 500
    inputs: [observation.state, observation.images.agentview, observation.images.robot0_eye_in_hand]
  eval:
    checkpoints: all
    selection_episodes: 50
    n_episodes: 100
    top_k: 3
    n_workers: 4
iql_policy:
  type: iql
  preset: paper
  device: cuda
ablations:
  seed: 0
  n_episodes: 100
  save_freq: 25000
  reaction_rounds: 3
pilot:
  success: 0.5
  seed_sd: 0.05
  power: 0.8
