# The paper's Nut Assembly (robosuite NutAssemblySquare) setting, for a machine with a GPU:
# two 84x84 cameras + proprioception, BC-RNN paper preset (LSTM 2x1000, ResNet-18 per camera),
# 50 warm-start demos, 3 rounds under the 1/3-of-demo-INTV-frames protocol, 500 x 1000 training steps.
# The simulated operator stands in for the person; pass --teleop.type=spacemouse for a human.
output_dir: outputs/rounds/nut_assembly
rounds: 3
method: sirius
# The protocol of the paper's experiments (Figs. 4-7); protocol: parallel runs Algorithm 1.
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
  init_from_previous: false
  # The paper's inputs: the two cameras and proprioception, never the object state.
  inputs: [observation.state, observation.images.agentview, observation.images.robot0_eye_in_hand]
# The paper's evaluation: every checkpoint (every 50 epochs of 500 steps) on selection trials, the
# best three on 100 other trials; the best one is deployed.
eval:
  checkpoints: all
  selection_episodes: 50
  n_episodes: 100
  top_k: 3
  n_workers: 4
