profile: default
source: configs/default.yaml
seed: 0
overrides: []
stage:
  name: flat
  env_id: hrl_highway/DrivingTask-v0
  learner: ppo
  total_timesteps: 4000000
  max_timesteps: null
  n_envs: 32
  vec_env: multi
  checkpoint_freq: 500000
  eval_episodes: 20
  select_freq: 100000
  select_episodes: 30
  select_max_offset: null
  select_min_speed: null
  select_max_over_limit: null
  select_max_speed_up: null
  gap_input_saturation: null
  log_interval: 10
  env_config:
    noise_scale: 1.0
    lane_reward_distance: 10.0
    lateral_acceleration_limit: 4.0
    observation: single
  hyperparams:
    learning_rate: lin_3.0e-4
    n_steps: 128
    gamma: 0.999
    ent_coef: 0.01
    batch_size: 512
    n_epochs: 10
    gae_lambda: 0.95
    clip_range: 0.2
  eval_env_config:
    start_lane: right
    destination_lane: same
    destination_distance:
    - 800.0
    - 1000.0
    speed_limiter: 1.0
