# The README main job as it was measured with ACT (configs/quickstart.yaml before its sixth-session
# recalibration: 3 rounds, batch 16) with LeRobot's ACT in place of bc_rnn: the same task, operator,
# demos, protocol, training steps and evaluation; only the policy differs. ACT is shrunk to
# train on a 2-core CPU (LeRobot's defaults: dim_model 512, 4 encoder layers, chunk 100), plans a
# 20-step chunk (1 s at 20 Hz) and executes 10 steps of it before planning again; its queue is dropped
# whenever the operator takes over or hands back. lr 1e-4 (LeRobot's ACT default 1e-5 is meant for
# 100k steps). Sizes were chosen for speed only; nothing here was tuned on results.
output_dir: outputs/rounds/quickstart_act
rounds: 3
method: sirius
protocol: rounds
env:
  task: NutAssemblySquare
  episode_length: 400
teleop:
  type: simulated
policy:
  type: act
  device: cpu
  chunk_size: 20
  n_action_steps: 10
  dim_model: 64
  n_heads: 4
  dim_feedforward: 256
  n_encoder_layers: 2
  n_decoder_layers: 1
  n_vae_encoder_layers: 1
  latent_dim: 16
  optimizer_lr: 0.0001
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
