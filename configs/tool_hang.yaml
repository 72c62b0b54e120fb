# The paper's Tool Hang setting, for a machine with a GPU and a person at a SpaceMouse (there is no
# scripted Tool Hang expert): two 128x128 cameras, BC-RNN paper preset, 80 warm-start demos, horizon 700.
output_dir: outputs/rounds/tool_hang
rounds: 3
method: sirius
# With a person deploying, Algorithm 1: round r+1 is collected by pi_r while pi_(r+1) trains.
protocol: parallel
env:
  task: ToolHang
  episode_length: 700
  cameras: [agentview, robot0_eye_in_hand]
  image_size: 128
teleop:
  type: spacemouse
policy:
  type: bc_rnn
  preset: paper
  device: cuda
warm_start:
  num_demos: 80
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
  inputs: [observation.state, observation.images.agentview, observation.images.robot0_eye_in_hand]
eval:
  checkpoints: all
  selection_episodes: 50
  n_episodes: 100
  n_workers: 4
