algo: gcdqn_td
algo_class: sb3_stitch.dqn.gcdqn.GCDQN
task_id: no_stitching-g5-b4
regime: no_stitching
task:
  regime: no_stitching
  grid_size: 5
  n_boxes: 4
  episode_length: 100
critic: small
variant: default
seed: 2
n_envs: 64
n_timesteps: 3001600
hyperparams:
  policy: MultiInputPolicy
  target: td
  learning_rate: 0.0003
  buffer_size: 64000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 100
  gradient_steps: 100
  goal_mixture:
    future: 0.5
    random: 0.5
  temperature_goals: random
  temperature_batch_size: null
  replay_buffer_kwargs: {}
  policy_kwargs:
    net_arch: small
    encoding: onehot
    gather_input: true
    n_critics: 2
    target_entropy: 1.1
    init_alpha: 1.0
    temperature_lr: 0.003
    precision: fp32
    optimizer_kwargs: null
  stats_window_size: 100
algo_name: gcdqn
conf:
  file: cpu/tuned/gcdqn_td.yml
  section: default
eval:
  freq: 160000
  episodes: 200
  seed: 10002
  splits:
  - train
  - test
checkpoint:
  freq: 160000
  max_interval_s: 600
support:
  track_pairs: false
device: cpu
clock: env steps
dataset: null
