# What `make train-all` runs: the paper's hyperparameters (see paper.yaml) with budgets sized so
# the whole pipeline finishes in about an hour on a 2-core laptop without a GPU. Values that
# depart from the paper say why in a clause; the measurements are in docs/decisions.md.
base: paper
stages:
  lane_keeping_left:
    total_timesteps: 1200000   # below the paper's 1.6M; 1M already drove full episodes (docs/decisions.md#d1)
    # beyond the paper: while no selection evaluation met the bounds below, train on, 150k steps at a time, up to
    # twice the budget (docs/decisions.md#d29)
    max_timesteps: 2400000
    checkpoint_freq: 200000
    # model selection (not in the paper): A2C at a constant learning rate does not settle, so the best of
    # periodic evaluations on their own seeds is kept (docs/decisions.md#d2)
    select_freq: 150000
    select_episodes: 5
    # of those, the best that kept within 0.3 m of the lane centre on average: the return hardly sees the offset
    # (docs/decisions.md#d24)
    select_max_offset: 0.3
    select_min_speed: 100.0    # km/h, the lane's lower limit: a network that stops keeps to the centre too
    select_max_over_limit: 0.01   # and that drove above 120 km/h for at most 1 % of their steps (docs/decisions.md#d27)
    # beyond the paper: the AP-Net's gap input enters as 4 tanh(D / 40 m), not D / 10 m: unbounded, a leader 150-200 m
    # ahead outweighed the car's own speed and the networks ran to 150 km/h behind it (docs/decisions.md#d27)
    gap_input_saturation: 4.0
    # the lateral reward pays for the lane centre, not the paper's 1 anywhere in the lane (docs/decisions.md#d3);
    # beyond the paper: the front wheels held within steady cornering at 4 m/s^2, for every stage and its evaluations:
    # the model's linear tyres let the right change steer at 120 km/h as if the car cornered at 43 m/s^2, and it left
    # the road (docs/decisions.md#d41)
    env_config: {centring: 0.5, lateral_acceleration_limit: 4.0}
    # beyond the paper: every evaluation (and the master's training) drives the car with a speed limiter that cuts its
    # drive at its lane's upper limit, so a network cannot speed past it, as the right lane's did behind a far leader;
    # the networks that choose increments train without it: with it they learned to lean on it and crashed
    # (docs/decisions.md#d31)
    eval_env_config: {speed_limiter: 1.0}
    hyperparams:
      # AP-Net: entropy weight 0.05, so it learns to brake for a slower leader (docs/decisions.md#d4); discount
      # 0.995 per 40 Hz step, a 5 s horizon that covers braking to the right lane's limits (docs/decisions.md#d5)
      longitudinal_kwargs: {ent_coef: 0.05, gamma: 0.995}
  lane_keeping_right:
    total_timesteps: 1200000   # as the left lane
    max_timesteps: 2400000     # as the left lane
    checkpoint_freq: 200000
    select_freq: 150000        # as the left lane
    # 20, not the left lane's 5: 5 episodes kept a network of seed 1 that rear-ended in 7 of 100 (docs/decisions.md#d42)
    select_episodes: 20
    select_max_offset: 0.3     # as the left lane
    select_min_speed: 60.0     # km/h, this lane's lower limit
    # beyond the paper: start at 60-120 km/h, not only within the lane's limits: a right lane change hands the car
    # over at the left lane's speed (docs/decisions.md#d25), and with the acceleration state it ended with, near full
    # braking (docs/decisions.md#d34)
    # centring and the lateral-acceleration limit as the left lane
    env_config: {centring: 0.5, lateral_acceleration_limit: 4.0, start_speed: [60.0, 120.0], start_acceleration: [-6.0, 3.0]}
    eval_env_config: {speed_limiter: 1.0}   # as the left lane
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05, gamma: 0.995}   # as the left lane
  lane_change_right:
    total_timesteps: 600000    # below the paper's 1.92M, to fit the budget (docs/decisions.md#d7)
    checkpoint_freq: 200000
    select_freq: 150000        # model selection as driving in lane; lane changes are short episodes
    select_episodes: 50        # 10 kept a network that crossed the line in 12 % of changes (docs/decisions.md#d23)
    # beyond the paper: start only where the master's safety mask would allow the change (docs/decisions.md#d8),
    # and a success must also be courteous to the new follower (docs/decisions.md#d9); the limiter as driving in lane
    env_config: {start_in_acceptable_gap: true, courteous_success: true, lateral_acceleration_limit: 4.0}
    eval_env_config: {speed_limiter: 1.0}   # as driving in lane (docs/decisions.md#d31)
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05, gamma: 0.995}   # as driving in lane (docs/decisions.md#d22)
  lane_change_left:
    # 600k as the right lane change stopped it at 47 of 50 successes with the limiter; its selections at 750k-1.05M
    # succeeded in 45-50 (docs/decisions.md#d41)
    total_timesteps: 1050000
    checkpoint_freq: 200000
    select_freq: 150000        # as the right lane change
    select_episodes: 50        # as the right lane change
    env_config: {start_in_acceptable_gap: true, courteous_success: true, lateral_acceleration_limit: 4.0}   # as the right lane change
    eval_env_config: {speed_limiter: 1.0}   # as driving in lane
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
  master:
    # MaskablePPO instead of the paper's A2C: A2C runs on this master never learned to head back for the
    # destination (docs/decisions.md#d10); a lane change is one option with its 5 s hand-over (docs/decisions.md#d11)
    learner: maskable_ppo
    # the options envs of a worker stepped together, their maneuver networks as one batch: same trajectories as
    # "multi", more decisions per second (docs/decisions.md#d13)
    vec_env: batched
    total_timesteps: 200000    # 6 epochs of decisions: the paper's curve plateaus after about 10 (docs/decisions.md#d12)
    checkpoint_freq: 25000
    select_freq: 25000         # model selection as the maneuvers
    # 20 episodes could not tell two masters apart (seed 1's differed in 2 of them, and the one kept declined the gaps
    # its mask allowed); 100 can, at about 30 s per evaluation (docs/decisions.md#d36)
    select_episodes: 100
    env_config:
      # beyond the paper: a lane change only when MOBIL's safety criterion holds for the new follower and the ego
      # car, with time gaps of at least 1 s; configs/paper.yaml keeps the paper's lanes mask (docs/decisions.md#d14)
      mask: safe
      # the car of the maneuvers' evaluations, with its speed limiter: the master learns over the maneuvers as they
      # are evaluated and deployed (docs/decisions.md#d31)
      speed_limiter: 1.0
      lateral_acceleration_limit: 4.0   # [m/s^2] the maneuvers' car (docs/decisions.md#d41)
      # 0.25 s of driving in lane per decision (the env's default: 1 s; the paper decides at 40 Hz): the master sees
      # the gaps of the lane it heads for four times as often (docs/decisions.md#d16)
      lane_keeping_duration: 10
      # the lane rewards per 5 steps instead of the paper's per step, so they no longer dwarf the +200 of reaching
      # the destination (docs/decisions.md#d15)
      lane_reward_interval: 5
      # beyond the paper: within 550 m of the destination the master may only head for the destination's lane (a
      # route planner's lane constraint); the safety mask still decides when (docs/decisions.md#d16)
      destination_approach: 550.0
      approach_ego_braking: 4.0   # [m/s^2] on the way back; IDM brakes up to 5 comfortably (docs/decisions.md#d16)
      reward_scale: 0.01       # option returns of order 1 for PPO's value and entropy weights
    hyperparams:
      gamma: 1.0               # undiscounted: tasks end (at the destination, at t_max at the latest)
      learning_rate: 3.0e-4    # the rest: MaskablePPO's defaults but n_steps 64 (x 32 envs = 2048 per rollout)
      n_steps: 64
      batch_size: 256
      n_epochs: 10
      gae_lambda: 0.95
      ent_coef: 0.01           # the paper's entropy weight
  flat:
    # one PPO network over the 26 indicators deciding both increments, instead of the paper's A2C pair: no A2C
    # variant measured returned to its destination's lane, this one reached 97 % of paper-protocol tasks on fresh
    # seeds (docs/decisions.md#d21); its env then observes one Box (env_config observation: single)
    learner: ppo
    total_timesteps: 4000000   # not given by the paper; the learning rate decays to 0 over it (docs/decisions.md#d21)
    checkpoint_freq: 500000
    # model selection as H-RL's stages, but frequent and on the paper's protocol: the flat policy's checkpoints swing
    # between 16 % and 94 % of paper-protocol tasks reached (docs/decisions.md#d21)
    select_freq: 100000
    select_episodes: 30
    # its evaluations with the speed limiter, as the maneuvers' (docs/decisions.md#d31)
    eval_env_config: {start_lane: right, destination_lane: same, destination_distance: [800.0, 1000.0], speed_limiter: 1.0}
    env_config:
      # the lane rewards per 10 m driven instead of per time: per time the flat policy, which sets its own speed,
      # earns most by dawdling in the high-speed lane (docs/decisions.md#d18)
      lane_reward_distance: 10.0
      lateral_acceleration_limit: 4.0   # [m/s^2] H-RL's car, so both drive the same car (docs/decisions.md#d41)
    hyperparams:
      # a discount whose horizon covers the task: 0.999 per step (25 s, some 750 m at 110 km/h; docs/decisions.md#d18)
      gamma: 0.999
      learning_rate: lin_3.0e-4   # PPO's default rate, decayed linearly to 0
      n_steps: 128               # x 32 envs = 4096 steps per rollout
      batch_size: 512
      n_epochs: 10
      gae_lambda: 0.95
      clip_range: 0.2
      ent_coef: 0.01             # the paper's entropy weight
