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
    # the lateral reward pays for the lane centre (1 - 0.5 (offset / half lane width)^2 in the lane, not the
    # paper's 1 anywhere in it): with the paper's reward the shipped networks drove 0.35 m (left) and 0.78 m
    # (right) off the centre on average (100 episodes, seeds 105000-105099); with it and the AP-Net discount
    # below, the right lane's network drove 0.05 m off (same seeds; 1.46 m with the discount alone).
    env_config: {centring: 0.5}
    hyperparams:
      # AP-Net entropy weight 0.05 instead of 0.01: measured with unscaled inputs, at 0.01 its
      # entropy collapsed within 150k steps and it never learned to brake for a slower leader (95 %
      # of deterministic 5000-step episodes ended in a rear-end collision after 2M steps); at 0.05
      # 0 of 10 after 1M. With the network inputs of hrl_highway.envs.indicators at 0.05: 7 of 7
      # clean 5000-step episodes at 105-108 km/h after 1.2M steps.
      # AP-Net discount 0.995 per 40 Hz step instead of 0.99 (a horizon of 5 s instead of 2.5 s): braking from
      # 100 to 60 km/h, the right lane's limits, takes longer than 2.5 s with the jerk-limited increments, and
      # at 0.99 the right lane's network rear-ended its leader in 10 of 100 5000-step episodes (seeds
      # 105000-105099, every failure a rear_end); trained at 0.995 (with centring) 0 of 100, at 0.998 4 of 100.
      longitudinal_kwargs: {ent_coef: 0.05, gamma: 0.995}
  lane_keeping_right:
    total_timesteps: 1200000   # as the left lane
    checkpoint_freq: 200000
    select_freq: 150000        # as the left lane
    select_episodes: 5
    env_config: {centring: 0.5}                               # as the left lane
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05, gamma: 0.995}   # as the left lane
  lane_change_right:
    # below the paper's 60 epochs (1.92M), to fit the budget: started in acceptable gaps (below), a seed-0 run at
    # 1.5M steps had 10 of 10 selection episodes successful at 150k, 300k and 450k steps, when it was stopped
    total_timesteps: 600000
    checkpoint_freq: 200000
    select_freq: 150000        # model selection as driving in lane; lane changes are short episodes
    select_episodes: 10
    # beyond the paper: the scenario starts only where the master's safety mask (mask: safe below) would allow
    # the change (envs/lane_change.py), the situations the hierarchy starts a lane change in. The previous
    # shipped networks (trained from any start), 100 episodes each, seeds 9000-9099: from any start 90 % (left)
    # and 81 % (right) successes, 53 % and 62 % courteous; from acceptable gaps 100 % and 100 %, 97 % and 100 %.
    # beyond the paper, too: a success must also be courteous (envs/lane_change_safety.py: the new follower never brakes
    # harder than 2 m/s^2 and no time gap falls under 0.5 s, else the episode is a failure, -100). Trained without it
    # (seed 0, 600k steps from acceptable gaps), the left change succeeded in 98 of 100 episodes from acceptable gaps
    # (seeds 9000-9099) but only 54 courteously (44 made the new follower brake harder than 2 m/s^2, up to 8); trained
    # with it, 100 and 97. The right change, whose new follower is slower, was 100 / 99 either way (seed 1 without
    # it: 97 % / 89 % on the report's seeds).
    env_config: {start_in_acceptable_gap: true, courteous_success: true}
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
  lane_change_left:
    total_timesteps: 600000    # as the right lane change
    checkpoint_freq: 200000
    select_freq: 150000        # as the right lane change
    select_episodes: 10
    env_config: {start_in_acceptable_gap: true, courteous_success: true}   # as the right lane change
    hyperparams:
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
  master:
    # MaskablePPO instead of the paper's A2C (SPEC section 5's stand-in), measured on this master: six
    # SemiMDPMaskableA2C runs (learning rate 1e-4 to 7e-4, ent_coef 0.01 to 0.1, gamma 0.999 to 1, reward_scale
    # 0.01, 18k to 60k decisions each; five reached a model-selection evaluation) chose "change left, then
    # stay" at every one of those evaluations, and
    # the previous default (A2C, 200k decisions) reached 0 % of paper-protocol tasks. In one of them after 25k
    # decisions V was 11.1 at 900 m and 8.8 at 50 m from a destination it could no longer reach; PPO, which
    # reuses each rollout for 10 epochs, had V 18.8 at 900 m and -1.1 at 50 m after 50k. With gamma = 1 it
    # discounts per decision and per 40 Hz step alike. The shipped master.zip is a MaskableA2C file holding
    # the same policy network (hrl_highway.shipping).
    # A lane change is one option with its 5 s hand-over (the options env's lane_change_handover_steps = 200,
    # the scenarios' rule), measured on the same maneuver networks and seed (hrl-highway eval --tasks 40
    # --seed 500): ending the option at completion gave a master (400k decisions, best at 275k) that switched
    # lanes 14-20 times in many tasks and reached 70 % of the paper-protocol tasks with 10 % collisions; with
    # the hand-over, 200k decisions, 98 % with 2 %.
    learner: maskable_ppo
    # each worker's 16 options envs stepped together, their maneuver networks evaluated as one batch per 40 Hz step
    # (agents/vec_env.py): the same trajectories as "multi"; measured (hrl-highway bench-train, 32 envs, 2-core
    # machine shared with a training, three runs): MaskablePPO 204-231 decisions/s against 193-199 on "multi" (168
    # before the networks were stacked and shared); the lane changes, whose hand-overs rarely coincide, gained nothing
    # and keep "multi"
    vec_env: batched
    total_timesteps: 200000    # 6 epochs of master decisions: the paper's curve plateaus after about 10
    checkpoint_freq: 25000
    select_freq: 25000         # model selection as the maneuvers
    select_episodes: 20        # a master episode is cheap (about 35 decisions); one episode is 20 % of 5
    env_config:
      # beyond the paper: a lane change only when MOBIL's safety criterion holds for the new follower and the
      # ego car, with time gaps of at least 1 s (hrl_highway/envs/lane_change_safety.py, where the gap rule is
      # measured; configs/paper.yaml keeps the paper's lanes mask). The shipped maneuvers and master of the
      # previous release (trained under the lanes mask), 100 paper-protocol tasks, seeds 5000-5099: 96 %
      # reached with 4 % collisions (3 rear_end, 1 side_lane_change) and 67 % of the lane changes courteous.
      mask: safe
      # the lane rewards per 10 steps (4 per second in the left lane, 2 in the right) instead of the paper's per
      # step: per step a task's lane rewards (about 1200) dwarf the +200, and the reward-optimal master gives up
      # the destination. Measured with rule-based masters on 30 paper-protocol tasks (go left when a gap opens,
      # return right within X m of the destination): X = 150 m reaches 70 % for a mean task reward of 1239,
      # X = 450 m reaches 100 % for 1171, staying left 10 % for 1159 (see hrl_highway.envs.driving_task).
      # Per second (the previous default) the master spent 5 % of its driving in the fast lane: the fast lane
      # earns about 9 more per task than the slow one (computed for 900 m at 110 against 80 km/h), against the
      # +200. Per 10 steps that is about 36, and staying left to the end (about 120) still earns less than
      # reaching the destination. Measured over the same maneuver networks on 100 tasks per protocol (seeds
      # 7000-7099, used for nothing else): per 10 steps (shipped) 86 % of the paper-protocol tasks reached, 37 % of
      # the time in the fast lane, random protocol 89 %; per 20 steps 99 %, 13 %, random 98 %; no collision in
      # either. The misses per 10 steps are the master still in the left lane at the destination (wrong_lane).
      # Per 5 steps (8 per second in the left lane, 4 in the right) with the 600 m approach below, which keeps the
      # destination reachable whatever the lane rewards: see destination_approach.
      lane_reward_interval: 5
      # beyond the paper: within 600 m of the destination the master may only head for the destination's lane (a
      # route planner's lane constraint, envs/maneuver_selection.py); the safety mask still decides when. Measured
      # on seeds 7000-7099 (100 tasks per protocol) over the previous release's maneuvers: without it (above) the
      # misses were the master changing left 270-310 m before the destination or declining gaps back; trained with
      # 450 m, 93 % of the paper-protocol tasks reached, 40 % of the time in the fast lane, 82 % driven as in the
      # paper (random protocol 93 %), every miss but one a right change masked for the whole approach (the ego car
      # 20-25 km/h faster than the low-speed lane); the same master driven with 600 m: 97 %, 32 %, 79 % (96 %),
      # with 750 m: 98 %, 20 %, 58 % (97 %); no collision in any.
      # Shortened to 450 m, with the ego car allowed to brake up to 4 m/s^2 behind its new leader on the way back
      # (approach_ego_braking; the new follower's bound stays MOBIL's 2): at 600 m the shipped master (trained with
      # 600) spent 16 % of the paper-protocol time in the fast lane (report seeds); driven at 450 m on seeds
      # 7000-7099 it reached 96 % (4 wrong_lane) with 23 % in the fast lane, and with 4 m/s^2 on the way back 99 %
      # (no collision). The decisions blocked in a 450 m approach (a master trained with 450 m over the previous
      # release's maneuvers, same seeds): 112 by the time gap behind alone, 102 by the gap ahead and the ego car's
      # braking, 94 by all three; accepting 0.5 s instead of 1 s behind a slower follower and ahead of a faster
      # leader left the shipped master at 95 %.
      # Now 600 m again, with per-5-step lane rewards (above) so that the fast lane still pays up to the approach:
      # the master trained with 450 m and per-10-step rewards reached 92 % of the paper-protocol tasks on the report's
      # seeds (8 still in the left lane at the destination); on seeds 7000-7099 it reached 95 % at 450 m, 96 % at
      # 525 m and 99 % at 600 m (30 % of the time in the fast lane), and a second master trained alike (after the
      # batched vec env) 99 % at 525 m and 100 % at 600 m but only 22 % and 19 % in the fast lane. Trained with 600 m
      # and per 5 steps (seed 0, same maneuvers, same seeds): 99 % reached, no collision, 32 % in the fast lane, 85 %
      # driven as in the paper; random protocol 98 %.
      destination_approach: 600.0
      approach_ego_braking: 4.0   # [m/s^2] highway-env's IDM brakes up to 5 m/s^2 comfortably (COMFORT_ACC_MIN)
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
    total_timesteps: 2000000   # not given by the paper: more than one driving-in-lane stage
    checkpoint_freq: 250000
    select_freq: 250000        # model selection as H-RL's stages, so the comparison is fair
    select_episodes: 5
    env_config:
      # the task's lane rewards (+1 / +0.5) per 10 m driven instead of per time (envs/driving_task.py): per unit of
      # time (per 10 steps, as the master), the flat policy, which sets its own speed, earns most by dawdling in
      # the high-speed lane until t_max (125 s at 10 km/h earn 500, reaching a destination 900 m ahead at 110 km/h
      # 260-320); the shipped flat policy trained so drove at 30 km/h, 85 % of the time in the high-speed lane,
      # and reached 0 of 100 paper-protocol tasks. The master cannot set its speed (its maneuvers do), so it keeps
      # the per-time rewards it was measured with.
      lane_reward_distance: 10.0
    hyperparams:
      # a discount whose horizon covers the task: 0.999 per step (25 s, some 750 m at 110 km/h). Measured on seeds
      # 7000-7099 (100 tasks per protocol), every variant with lane rewards per 10 m: at 0.99 108 km/h, 0 % of the
      # paper-protocol tasks reached (88 passed the destination in the high-speed lane, 11 collisions), random
      # protocol 42 %; at 0.999 107 km/h, 0 % (100 in the wrong lane, no collision), random 43 % (3 % collisions);
      # at 0.999 with potential-based destination shaping (destination_shaping 100 within 500 m) 0 % (98 in the
      # wrong lane, 2 collisions), random 43 %. None learned to change back to the low-speed lane before its
      # destination. Also tried, same seeds, none shipped: the potential growing with the lateral approach to the
      # destination's lane (w 100 within 500 m) 1 % (93 in the wrong lane); training tasks whose destination is in the
      # start lane (the paper protocol's kind) 0 % (100 in the wrong lane: from the low-speed lane it still changed
      # to the high-speed one); straddling the middle line for more than 3 s as an irregularity (terminal, 0) with
      # that lateral potential: 0 of 5 selection episodes reached at 500k steps, stopped. In the traces the flat
      # policy drives about 1.4 m right of the high-speed lane's centre, its body over the middle line. With a
      # lane-centring penalty on the lateral network (env config centring 0.1, envs/driving_task.py) 0 % (98 in the
      # wrong lane), random 44 %, 1.1 m right of the centre; with it and the destination shaping above 0 % (99),
      # random 43 %, 0.4 m left of the centre at 68 km/h: centred, but still never back in the low-speed lane.
      gamma: 0.999
      longitudinal_kwargs: {ent_coef: 0.05}   # as driving in lane
