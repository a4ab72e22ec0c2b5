# The paper's setting (Duan et al. 2020): 32 parallel learners, n = 10-step returns, gamma 0.99,
# entropy weight 0.01, RMSProp (decay 0.99, SB3's A2C default), learning rate 1e-4, separate
# 2x256 ELU policy and value networks (ManeuverA2C's defaults), training noise M = 1.
# Budgets: the paper's curves plateau after about 50 epochs (driving in lane), 60 epochs (lane
# changes) and 10 epochs (master), one epoch = 1000 updates of 32 actions = 32,000 env steps.
seed: 0
stages:
  lane_keeping_left:
    total_timesteps: 1600000   # 50 epochs
    n_envs: 32
    env_config: {noise_scale: 1.0}
    hyperparams: {learning_rate: 1.0e-4, n_steps: 10, gamma: 0.99, ent_coef: 0.01}
  lane_keeping_right:
    total_timesteps: 1600000   # 50 epochs
    n_envs: 32
    env_config: {noise_scale: 1.0}
    hyperparams: {learning_rate: 1.0e-4, n_steps: 10, gamma: 0.99, ent_coef: 0.01}
  lane_change_right:
    total_timesteps: 1920000   # 60 epochs
    n_envs: 32
    env_config: {noise_scale: 1.0}
    hyperparams: {learning_rate: 1.0e-4, n_steps: 10, gamma: 0.99, ent_coef: 0.01}
  lane_change_left:
    total_timesteps: 1920000   # 60 epochs
    n_envs: 32
    env_config: {noise_scale: 1.0}
    hyperparams: {learning_rate: 1.0e-4, n_steps: 10, gamma: 0.99, ent_coef: 0.01}
  master:
    total_timesteps: 320000    # 10 epochs of master decisions
    n_envs: 32
    learner: maskable_a2c
    env_config: {mask: lanes}  # the paper masks only unavailable maneuvers (no gap acceptance)
    hyperparams: {learning_rate: 1.0e-4, n_steps: 10, gamma: 0.99, ent_coef: 0.01}
  flat:
    total_timesteps: 1920000   # as long as a lane change: the paper does not say
    n_envs: 32
    env_config: {noise_scale: 1.0}
    hyperparams: {learning_rate: 1.0e-4, n_steps: 10, gamma: 0.99, ent_coef: 0.01}
