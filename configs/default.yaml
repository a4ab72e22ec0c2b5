# What `make train-all` runs: the paper's hyperparameters (see paper.yaml) with budgets sized so
# the whole pipeline finishes in about an hour on a 2-core laptop without a GPU. Values that
# depart from the paper carry their reason beside them.
base: paper
stages:
  lane_keeping_left:
    total_timesteps: 2000000   # the paper's 50 epochs (1.6M) plus margin for our traffic
    checkpoint_freq: 250000
  lane_keeping_right:
    total_timesteps: 2000000   # as the left lane
    checkpoint_freq: 250000
  lane_change_right:
    total_timesteps: 1500000   # below the paper's 60 epochs: the episodes are short and the budget tight
    checkpoint_freq: 250000
  lane_change_left:
    total_timesteps: 1500000   # as the right lane change
    checkpoint_freq: 250000
  master:
    total_timesteps: 200000    # 6 epochs of master decisions: the paper's curve plateaus after about 10
    checkpoint_freq: 25000
  flat:
    total_timesteps: 3000000   # the flat policy gets the budget of both driving-in-lane stages
    checkpoint_freq: 250000
