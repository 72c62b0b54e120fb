# Sirius on an SO-101 arm with its leader arm (docs/hardware.md). Set the ports and ids to yours,
# calibrate both arms with LeRobot first, and describe the task. The person demonstrates with the
# leader, takes over with `t` (or a pedal typing it) when the policy is about to fail, and ends every
# episode with `y` (success) or `n` (failure); `x` is the emergency stop.
output_dir: outputs/rounds/so101
rounds: 3
method: sirius
protocol: rounds
robot:
  type: so101_follower
  port: /dev/ttyACM0
  id: my_follower
dataset:
  single_task: put the cube in the bowl
  fps: 30
  episode_time_s: 30
  reset_time_s: 10
  video: true
teleop:
  type: so101_leader
  port: /dev/ttyACM1
  id: my_leader
policy:
  type: act
  device: cuda
warm_start:
  num_demos: 20
deployment:
  intv_fraction: 0.3333333333
  max_episodes: 40
memory:
  strategy: lfi
train:
  steps: 20000
  batch_size: 8
  save_freq: 5000
  log_freq: 500
# As the paper did on its real robot: every checkpoint on a few operator-judged trials, then the best
# one on more; that one is deployed in the next round.
eval:
  checkpoints: all
  selection_episodes: 3
  selection_seed: 0
  n_episodes: 10
  seed: 100000
  top_k: 1
  n_workers: 1
