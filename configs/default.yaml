# What `make train-all` runs: the paper's hyperparameters (see paper.yaml) with budgets sized so
# the whole pipeline finishes in about an hour on a 2-core laptop without a GPU. Values that
# depart from the paper carry their reason beside them.
base: paper
stages:
  lane_keeping_left:
    total_timesteps: 1200000   # below the paper's 50 epochs (1.6M): 1M already drove 10/10 full episodes
    checkpoint_freq: 200000
    # model selection (not in the paper): A2C at a constant learning rate does not settle; one run's
    # deterministic policy drove 4/4 clean 5000-step episodes at 1.0M steps and departed from its lane
    # in 20/20 at 1.2M (unscaled inputs). Every 150k steps 5 episodes on their own seeds; the best
    # model is kept.
    select_freq: 150000
    select_episodes: 5
    hyperparams:
      # AP-Net entropy weight 0.05 instead of 0.01: measured with unscaled inputs, at 0.01 its
      # entropy collapsed within 150k steps and it never learned to brake for a slower leader (95 %
      # of deterministic 5000-step episodes ended in a rear-end collision after 2M steps); at 0.05
      # 0 of 10 after 1M. With the network inputs of hrl_highway.envs.indicators at 0.05: 7 of 7
      # clean 5000-step episodes at 105-108 km/h after 1.2M steps.
      longitudinal_kwargs: {ent_coef: 0.05}
  lane_keeping_right:
    total_timesteps: 1200000   # as the left lane
    checkpoint_freq: 200000
    select_freq: 150000        # as the left lane
    select_episodes: 5
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as the left lane
  lane_change_right:
    total_timesteps: 1500000   # below the paper's 60 epochs (1.92M): to fit the budget
    checkpoint_freq: 250000
    select_freq: 150000        # model selection as driving in lane; lane changes are short episodes
    select_episodes: 10
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
  lane_change_left:
    total_timesteps: 1500000   # as the right lane change
    checkpoint_freq: 250000
    select_freq: 150000        # as the right lane change
    select_episodes: 10
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
  master:
    total_timesteps: 200000    # 6 epochs of master decisions: the paper's curve plateaus after about 10
    checkpoint_freq: 25000
    select_freq: 25000         # model selection as the maneuvers
    select_episodes: 5
    hyperparams:
      # gamma 0.999 per 40 Hz step instead of the paper's 0.99 (the master's options env and its learner
      # discount per simulation step, SPEC section 5 leaves open what the paper's master discounts per):
      # at 0.99 the +200 of the destination 10 s (400 steps) ahead is worth 200 * 0.99^400 = 3.6, less
      # than the left lane's extra +0.5 per step over the same 10 s (about 49), so the best policy never
      # returns to the destination lane. At 0.999 returning pays from about 5-8 s before the destination
      # (a lane change takes 3-4 s).
      gamma: 0.999
      # learning rate 7e-4 (SB3's A2C default) and 5 steps per update instead of 1e-4 and 10: 200k master
      # decisions are only 625 updates of 32 x 10; at 1e-4 the deterministic master chose the same maneuver
      # at every one of 8 evaluations over 200k decisions (measured), i.e. it had not moved from its start
      learning_rate: 7.0e-4
      n_steps: 5
  flat:
    total_timesteps: 2000000   # not given by the paper: more than one driving-in-lane stage
    checkpoint_freq: 250000
    select_freq: 250000        # model selection as H-RL's stages, so the comparison is fair
    select_episodes: 5
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
