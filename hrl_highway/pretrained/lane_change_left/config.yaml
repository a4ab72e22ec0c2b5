profile: default
source: configs/default.yaml
seed: 0
overrides: []
stage:
  name: lane_change_left
  env_id: hrl_highway/LaneChangeLeft-v0
  learner: maneuver_a2c
  total_timesteps: 1050000
  max_timesteps: null
  n_envs: 32
  vec_env: multi
  checkpoint_freq: 200000
  eval_episodes: 20
  select_freq: 150000
  select_episodes: 50
  select_max_offset: null
  select_min_speed: null
  select_max_over_limit: null
  select_max_speed_up: null
  gap_input_saturation: null
  log_interval: 10
  env_config:
    noise_scale: 1.0
    start_in_acceptable_gap: true
    courteous_success: true
    lateral_acceleration_limit: 4.0
  hyperparams:
    learning_rate: 0.0001
    n_steps: 10
    gamma: 0.99
    ent_coef: 0.01
    longitudinal_kwargs:
      ent_coef: 0.05
  eval_env_config:
    speed_limiter: 1.0
