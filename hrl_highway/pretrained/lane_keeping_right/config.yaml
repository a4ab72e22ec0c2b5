profile: default
source: configs/default.yaml
seed: 0
overrides: []
stage:
  name: lane_keeping_right
  env_id: hrl_highway/LaneKeeping-v0
  learner: maneuver_a2c
  total_timesteps: 1200000
  max_timesteps: 2400000
  n_envs: 32
  vec_env: multi
  checkpoint_freq: 200000
  eval_episodes: 20
  select_freq: 150000
  select_episodes: 5
  select_max_offset: 0.3
  select_min_speed: 60.0
  select_max_over_limit: null
  select_max_speed_up: null
  gap_input_saturation: null
  log_interval: 10
  env_config:
    noise_scale: 1.0
    centring: 0.5
    lateral_acceleration_limit: 4.0
    start_speed:
    - 60.0
    - 120.0
    start_acceleration:
    - -6.0
    - 3.0
    lane: right
  hyperparams:
    learning_rate: 0.0001
    n_steps: 10
    gamma: 0.99
    ent_coef: 0.01
    longitudinal_kwargs:
      ent_coef: 0.05
      gamma: 0.995
  eval_env_config:
    speed_limiter: 1.0
