# The tiny end-to-end run of lift_tiny.yaml with LeRobot's ACT (tiny sizes) in place of bc_rnn: the test
# suite's check that rounds run any registered LeRobot policy.
output_dir: outputs/rounds/lift_tiny_act
rounds: 2
method: sirius
protocol: rounds
env:
  task: Lift
  episode_length: 120
teleop:
  type: simulated
policy:
  type: act
  device: cpu
  chunk_size: 8
  n_action_steps: 8
  dim_model: 32
  n_heads: 2
  dim_feedforward: 64
  n_encoder_layers: 1
  n_decoder_layers: 1
  n_vae_encoder_layers: 1
  latent_dim: 8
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
