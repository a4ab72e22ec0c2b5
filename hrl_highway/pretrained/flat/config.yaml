profile: default
source: configs/default.yaml
seed: 0
overrides: []
stage:
  name: flat
  env_id: hrl_highway/DrivingTask-v0
  learner: maneuver_a2c
  total_timesteps: 2000000
  n_envs: 32
  vec_env: multi
  checkpoint_freq: 250000
  eval_episodes: 20
  select_freq: 250000
  select_episodes: 5
  log_interval: 10
  env_config:
    noise_scale: 1.0
    lane_reward_distance: 10.0
  hyperparams:
    learning_rate: 0.0001
    n_steps: 10
    gamma: 0.999
    ent_coef: 0.01
    longitudinal_kwargs:
      ent_coef: 0.05
  eval_env_config: {}
