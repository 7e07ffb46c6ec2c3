algo: gcdqn_td
algo_class: sb3_stitch.dqn.gcdqn.GCDQN
task_id: quarters-g6-b4
regime: quarters
task:
  regime: quarters
  grid_size: 6
  n_boxes: 4
  episode_length: 100
  quarter_size: null
  quarter_filter: false
critic: small
variant: raw
seed: 0
n_envs: 64
n_timesteps: 6003200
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
    encoding: raw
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
  file: cpu/tuned_quarters/gcdqn_td.yml
  section: default
eval:
  freq: 200000
  episodes: 200
  seed: 10000
  splits:
  - train
  - test
checkpoint:
  freq: 204800
  max_interval_s: 600
support:
  track_pairs: false
device: cpu
clock: env steps
dataset: null
