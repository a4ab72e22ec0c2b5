profile: default
source: configs/default.yaml
seed: 0
overrides:
- lane_keeping_right.env_config.start_acceleration=[-6.0, 3.0]
stage:
  name: master
  env_id: hrl_highway/ManeuverSelection-v0
  learner: maskable_ppo
  total_timesteps: 200000
  max_timesteps: null
  n_envs: 32
  vec_env: batched
  checkpoint_freq: 25000
  eval_episodes: 20
  select_freq: 25000
  select_episodes: 20
  select_max_offset: null
  select_min_speed: null
  select_max_over_limit: null
  select_max_speed_up: null
  gap_input_saturation: null
  log_interval: 10
  env_config:
    mask: safe
    speed_limiter: 1.0
    lane_keeping_duration: 10
    lane_reward_interval: 5
    destination_approach: 550.0
    approach_ego_braking: 4.0
    reward_scale: 0.01
  hyperparams:
    learning_rate: 0.0003
    n_steps: 64
    gamma: 1.0
    ent_coef: 0.01
    batch_size: 256
    n_epochs: 10
    gae_lambda: 0.95
  eval_env_config: {}
