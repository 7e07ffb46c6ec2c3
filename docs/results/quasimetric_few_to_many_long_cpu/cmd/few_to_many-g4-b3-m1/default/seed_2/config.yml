algo: cmd
algo_class: sb3_stitch.cmd.cmd.CMD
task_id: few_to_many-g4-b3-m1
regime: few_to_many
task:
  regime: few_to_many
  grid_size: 4
  n_boxes: 3
  episode_length: 100
  n_on_target: 1
critic: small
variant: default
seed: 2
n_envs: 64
n_timesteps: 2400000
hyperparams:
  policy: MultiInputPolicy
  loss: sigmoid_bce
  logsumexp_penalty: 0.0
  learning_rate: 0.001
  buffer_size: 64000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 100
  gradient_steps: 100
  goal_mixture:
    future: 1.0
  temperature_goals: random
  temperature_batch_size: null
  replay_buffer_kwargs: {}
  policy_kwargs:
    energy: mrn
    repr_dim: 64
    n_components: 8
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
algo_name: cmd
conf:
  file: cpu/tuned/cmd.yml
  section: default
eval:
  freq: 80000
  episodes: 200
  seed: 10002
  splits:
  - train
  - test
checkpoint:
  freq: 83200
  max_interval_s: 600
support:
  track_pairs: false
device: cpu
clock: env steps
dataset: null
