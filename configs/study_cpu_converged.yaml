# The study again on this 2-core CPU, in the converged regime (issue 26; docs/study.md, docs/results.md):
# the design of configs/study_cpu.yaml (NutAssemblySquare, low-dim, simulated operator, 3 seeds x 3
# rounds for Sirius, IWR, BC-RNN and IQL), with every policy trained to the plateau of the learning
# curve and evaluated on its last 3 checkpoints; of the ablations, P*(intv) and class removal.
#
# The preset, chosen by the rule of docs/benchmarks.md ("Learning curves") from pi_1's learning curves
# only (never from round results): the cheapest setting whose success has plateaued over both training
# seeds (from the plateau point on, no larger budget on the grid differs from it by the detectable
# difference of 50 trials nor on the same trials by an exact McNemar test at 5 %), within 10 minutes
# of training per policy at the idle-machine timing pass's pace. Only w256_b64 and w400_b64 have two
# training seeds. w256_b64 plateaus at 512k windows (success 0.34 and 0.44 on the two seeds), 8000
# steps at 0.033 s per step: 4.4 min. w400_b64 cannot plateau before 256k (its first seed's plateau),
# 4000 steps at 0.099 s: 6.6 min. So: LSTM 2 x 256, batch 64, 512k windows for pi_1.
#
# Budget that grows with the memory (docs/study.md, "Training budget"): 128.7 passes over the memory,
# which is 512k windows on the 3978 frames of the curves' 30 demos, so a later policy sees each frame
# as often as pi_1 did; capped at 32000 steps (2048k windows, 4 x pi_1's budget, about 20 min at the
# study's pace), which binds only once a memory holds 4 x the demos' frames (the first study's round-1
# memory held 1.56 x; in this study it never bound: at most 30746 steps, on 15289 frames).
# Resumable: rerun the same command after a stop, with --archive to carry finished stages between
# machines; --report_only reports on what has finished.
output_dir: outputs/study/study_cpu_converged
seeds: [0, 1, 2]
methods: [sirius, iwr, bc, iql]
jobs: 2
# The ablations asked for beside the methods, and modes_sampler: the plain Sirius weighting on the
# same round-1 memory, which the P*(intv) and class-removal variants are compared with (their
# reference); --only=methods,memory,... runs others on the same runs.
only: methods,p_intv,classes,modes_sampler
base:
  rounds: 3
  protocol: rounds
  # Only the banner's run-time estimate uses it: two stages side by side at one core each, from the
  # timing pass (64 windows per 0.033 s on both cores, halved) and the first study's 23 frames/s.
  pace:
    env_steps_per_s: 23
    train_samples_per_s: 980
  env:
    task: NutAssemblySquare
    episode_length: 400
  teleop:
    type: simulated
  policy:
    type: bc_rnn
    preset: cpu
    rnn_hidden_dim: 256
    device: cpu
    # 1e-3 rather than the paper's 1e-4, as in the learning curves the preset comes from.
    optimizer_lr: 0.001
  warm_start:
    num_demos: 30
  deployment:
    intv_fraction: 0.3333333333
    max_episodes: 60
  memory:
    strategy: lfi
  train:
    epochs: 128.7
    max_steps: 32000
    batch_size: 64
    # A checkpoint every 1000 steps and one at the last step; eval.last_k reads the last 3. pi_1
    # trains ceil(128.7 x its demos' frames / 64) steps: 7893, 8231 and 7851 on seeds 0-2 (3925, 4093
    # and 3904 frames), so its last 3 checkpoints are 6000, 7000, 7893 / 7000, 8000, 8231 / 6000,
    # 7000, 7851 steps (384k-505k, 448k-527k, 384k-502k windows). The last two can lie as close as
    # 38 steps (16000 and 16038, seed 1's pi_2); every policy's steps: docs/results.md, "Training
    # budget per policy".
    save_freq: 1000
    log_freq: 1000
  eval:
    checkpoints: last_k
    last_k: 3
    n_episodes: 50
    n_workers: 2
iql_policy:
  type: iql
  preset: cpu
  device: cpu
  # IQL has no learning curve of its own here; it gets the same budget in passes over the memory.
  optimizer_lr: 0.001
ablations:
  seed: 0
  n_episodes: 30
  save_freq: 1000
  p_intv_steps: 5
  classes: [demo, intv, preintv]
# Stated before the run: pi_1's mean success at the preset's plateau over the two training seeds, and
# their spread as the seed standard deviation.
pilot:
  success: 0.39
  seed_sd: 0.07
  power: 0.8
