profile: default
source: /work/main/configs/default.yaml
seed: 0
stage:
  name: master
  env_id: hrl_highway/ManeuverSelection-v0
  learner: maskable_a2c
  total_timesteps: 200000
  n_envs: 32
  vec_env: multi
  checkpoint_freq: 25000
  eval_episodes: 20
  select_freq: 25000
  select_episodes: 5
  log_interval: 10
  env_config: {}
  hyperparams:
    learning_rate: 0.0007
    n_steps: 5
    gamma: 0.999
    ent_coef: 0.01
