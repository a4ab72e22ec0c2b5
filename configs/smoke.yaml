# A tiny run of the whole pipeline (exercised by `make test`): every stage trains a few hundred
# steps on 2 envs in this process and is evaluated on 2 short episodes. It checks the plumbing,
# not the learning.
base: paper
stages:
  lane_keeping_left:
    total_timesteps: 320
    n_envs: 2
    vec_env: dummy
    checkpoint_freq: 160
    select_freq: 160           # model selection exercised on a maneuver and on the master
    select_episodes: 1
    eval_episodes: 2
    log_interval: 1
    env_config: {duration: 100}
  lane_keeping_right:
    total_timesteps: 320
    n_envs: 2
    vec_env: dummy
    checkpoint_freq: 160
    eval_episodes: 2
    log_interval: 1
    env_config: {duration: 100}
  lane_change_right:
    total_timesteps: 320
    n_envs: 2
    vec_env: dummy
    checkpoint_freq: 160
    eval_episodes: 2
    log_interval: 1
    env_config: {duration: 100}
  lane_change_left:
    total_timesteps: 320
    n_envs: 2
    vec_env: dummy
    checkpoint_freq: 160
    eval_episodes: 2
    log_interval: 1
    env_config: {duration: 100}
  master:
    total_timesteps: 40
    n_envs: 2
    vec_env: dummy
    checkpoint_freq: 20
    select_freq: 20
    select_episodes: 1
    eval_episodes: 2
    log_interval: 1
    env_config: {duration: 400, lane_keeping_duration: 40, destination_distance: [150.0, 200.0]}
  flat:
    total_timesteps: 320
    n_envs: 2
    vec_env: dummy
    checkpoint_freq: 160
    eval_episodes: 2
    log_interval: 1
    env_config: {duration: 100}
