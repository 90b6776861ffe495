# HiTS (sb3_hits.HiTS) hyperparameters in rl-zoo's format, one entry per environment of sb3_hits_envs.
#
# Values come from the paper's tuned configurations (SPEC §5) translated to SB3's names:
#   learner_kwargs    what both levels share (learning rate, τ, network, batch size, gradient steps per env
#                     step, learning_starts = env steps of uniform random actions before training);
#   low_kwargs        the lower level (level 0): entropy coefficient and discount;
#   high_kwargs       the higher level (level 1);
#   ent_coef          a float is a fixed α; "auto" is SAC's entropy tuning towards target_entropy;
#   delta_t_cost      w of the "goal" reward form (0 if the goal is reached, else -1) - w·Δt/Δt_max;
#   subgoal_budget    timed subgoals per episode; Δt_max = T / subgoal_budget.
# A value marked "not tuned" is not given by the paper: it is a sensible choice, not a tuned one.
# Every entry otherwise runs on HiTS's defaults: the lower level acts deterministically while a subgoal is tested
# (deterministic_testing: true; the Platforms entries keep it stochastic, see there), the higher level's batches
# are drawn as stored hindsight copies (high_kwargs.hindsight_sampling: copies; the lower level's: transition),
# γ 0.99 / 0.97, and the higher critic is squashed to (-∞, 0) unless the env maximises a return. Results tables
# name the settings of each row.
# Override any value on the command line, e.g. `-params high.learning_rate:1e-3 batch_size:256`.

# Platforms keeps the lower level stochastic while a subgoal is tested, as the released code did: measured
# here on FastSAC to 1.5e6 steps, 0.70 ± 0.40 over 5 seeds (every seed succeeding at some evaluation) against
# 0.00 for one seed with deterministic testing and SB3's draw (benchmarks/results/Platforms-v1/table.md).
Platforms-v1:
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  subgoal_budget: 10
  deterministic_testing: false
  delta_t_cost: 0.0532
  learner_kwargs:
    learning_rate: 1.94e-4
    tau: 0.0214
    batch_size: 512
    gradient_steps: 0.5
    learning_starts: 20000
    policy_kwargs: {net_arch: [32, 32]}
  low_kwargs: {buffer_size: 5000000, ent_coef: 0.00419, gamma: 0.99}
  high_kwargs: {ent_coef: 1.117, gamma: 0.97}

# Platforms on the original's Box2D physics (a twin of Platforms-v1 to compare the engines).
PlatformsBox2D-v1:  # the values of Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  subgoal_budget: 10
  deterministic_testing: false
  delta_t_cost: 0.0532
  learner_kwargs:
    learning_rate: 1.94e-4
    tau: 0.0214
    batch_size: 512
    gradient_steps: 0.5
    learning_starts: 20000
    policy_kwargs: {net_arch: [32, 32]}
  low_kwargs: {buffer_size: 5000000, ent_coef: 0.00419, gamma: 0.99}
  high_kwargs: {ent_coef: 1.117, gamma: 0.97}

# Platforms with the episode time in the observation (made for HAC+time); HiTS runs on it unchanged.
PlatformsTime-v1:  # not tuned: the values of Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  subgoal_budget: 10
  deterministic_testing: false
  delta_t_cost: 0.0532
  learner_kwargs:
    learning_rate: 1.94e-4
    tau: 0.0214
    batch_size: 512
    gradient_steps: 0.5
    learning_starts: 20000
    policy_kwargs: {net_arch: [32, 32]}
  low_kwargs: {ent_coef: 0.00419, gamma: 0.99}
  high_kwargs: {ent_coef: 1.117, gamma: 0.97}

# Drawbridge runs without the paper's subgoal budget of 5, keeping its Δt_max of 200 and testing penalty of -5.
# With the budget, a higher level that has not yet seen the goal reached chooses short subgoals (the Δt cost
# makes them cheaper), and its 5 subgoals end every episode before the bridge opens at step 563: one JAX seed of
# 3 never succeeded (-847 ± 114 at 5e5). Without it, 3 of 3 JAX seeds succeed from 2e4 steps on
# (benchmarks/results/Drawbridge-v1/table.md, delta_t_hits.md).
Drawbridge-v1:
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  subgoal_budget: null
  delta_t_max: 200
  testing_penalty: -5
  delta_t_cost: 2.2555
  learner_kwargs:
    learning_rate: 7.23e-5
    tau: 0.314
    batch_size: 256
    gradient_steps: 1.0
    learning_starts: 0
    policy_kwargs: {net_arch: [32, 32]}
  low_kwargs: {ent_coef: 0.0541, gamma: 0.99}
  high_kwargs: {ent_coef: 0.0207, gamma: 0.97}

Tennis2D-v1:
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  subgoal_budget: 8
  delta_t_cost: 0.0  # the paper's Tennis2D configuration has no Δt cost
  learner_kwargs:
    learning_rate: 5.68e-4
    tau: 8.9e-5
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 20000  # not tuned
    policy_kwargs: {net_arch: [64, 64, 64]}
  low_kwargs: {buffer_size: 20000000, ent_coef: auto_0.368, target_entropy: -3.0, gamma: 0.99}
  high_kwargs: {ent_coef: auto_0.368, target_entropy: -9.7, gamma: 0.97}

# Tennis2D on the original's Box2D physics (a twin of Tennis2D-v1 to compare the engines).
Tennis2DBox2D-v1:  # the values of Tennis2D-v1
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  subgoal_budget: 8
  delta_t_cost: 0.0  # the paper's Tennis2D configuration has no Δt cost
  learner_kwargs:
    learning_rate: 5.68e-4
    tau: 8.9e-5
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 20000  # not tuned
    policy_kwargs: {net_arch: [64, 64, 64]}
  low_kwargs: {buffer_size: 20000000, ent_coef: auto_0.368, target_entropy: -3.0, gamma: 0.99}
  high_kwargs: {ent_coef: auto_0.368, target_entropy: -9.7, gamma: 0.97}

UR5Reacher-v1:
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  subgoal_budget: 24
  delta_t_cost: 4.347
  learner_kwargs:
    learning_rate: 4.97e-4
    tau: 0.0273
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 5000  # not tuned
    policy_kwargs: {net_arch: [64, 64, 64]}
  low_kwargs: {ent_coef: 5.3e-4, gamma: 0.99}
  # The released configuration draws the higher level's hindsight goals from the whole episode.
  high_kwargs: {ent_coef: auto, target_entropy: -13.2, gamma: 0.97, goal_selection_strategy: episode, hindsight_sampling: transition}

PendulumHAC-v1:
  n_timesteps: !!float 1.5e5
  policy: MultiInputPolicy
  subgoal_budget: 22
  delta_t_cost: 3.648
  learner_kwargs:
    learning_rate: 6.44e-3
    tau: 0.0126
    batch_size: 256
    gradient_steps: 1.0
    learning_starts: 5000  # not tuned
    policy_kwargs: {net_arch: [32, 32]}
  low_kwargs: {ent_coef: auto, target_entropy: -2.6, gamma: 0.99}
  high_kwargs: {ent_coef: 2.525, gamma: 0.99}  # Pendulum's higher level discounts with 0.99

# The released configuration (RELEASED_CONFIGS §3.4), whose search also tuned each level's learning rate and the
# budget: Δt_max = 700 / 22 ≈ 31.8, Δt_min 19; the lower level's thresholds are the env's (0.4, 0.4, 0.2, 0.8, 0.8).
AntFourRooms-v1:
  n_timesteps: !!float 1.2e6
  policy: MultiInputPolicy
  subgoal_budget: 22
  delta_t_min: 19.0
  delta_t_cost: 1.211
  learner_kwargs:
    tau: 0.001086
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 10000  # not tuned
    policy_kwargs: {net_arch: [64, 64, 64]}
  low_kwargs: {buffer_size: 1200000, learning_rate: 9.289e-4, ent_coef: 0.002610, gamma: 0.99}
  high_kwargs: {learning_rate: 2.733e-3, ent_coef: 1.1267, gamma: 0.97}

# Return objective: the higher level is rewarded with the segment's env return ("return" form) and its
# hindsight goals are off (the task's goal never changes, and relabeled rewards assume -1 per step).
# Not tuned: the released code has no Ball-in-cup configuration. The search (docs/guide/tuning.md; run again, it
# resumes), two workers on one study (each: 12 trials of 3 seeds × 1e5 steps, the objective the mean return over 5
# evaluations of 5 episodes; about 3 h on the JAX learner at 5.3 min per 1e5 steps):
#   sb3-hits tune --algo hits --env BallInCup-v1 -n 100000 --n-trials 12 --max-total-trials 24 --n-seeds 3
#     --n-evaluations 5 --eval-episodes 5 --objective-range 1 100000 --pruner median --n-startup-trials 6
#     --storage benchmarks/results/BallInCup-v1/tune_hits.db --study-name hits-BallInCup-v1 -params learner:jax
# No subgoal budget: a budget of 20 ended the evaluation episodes after 20 subgoals of mean Δt ≈ 27, about 545 of
# the 1000 steps, and so capped the return. Seed 0 at 3e5 on the JAX learner (benchmarks/results/BallInCup-v1/):
# with the budget 209 (mean 181 over the evaluations from 1.5e5, best 316); without it, Δt_max 50 and penalty -20
# kept, 559 (mean 540, best 854). One seed each.
BallInCup-v1:
  n_timesteps: !!float 3e5
  policy: MultiInputPolicy
  subgoal_budget: null
  delta_t_max: 50
  testing_penalty: -20
  high_reward: return
  subgoal_cost: 1.0
  learner_kwargs:
    learning_rate: 3.0e-4
    tau: 0.005
    batch_size: 256
    gradient_steps: 0.5
    learning_starts: 5000
    policy_kwargs: {net_arch: [64, 64]}
  low_kwargs: {ent_coef: auto, gamma: 0.99}
  high_kwargs: {ent_coef: auto, gamma: 0.97, n_sampled_goal: 0}

# Not from the paper: the project's small timing task (settings of sb3_hits_envs.momentum_gate.HITS_KWARGS,
# solved within ~1e4 steps), no subgoal budget.
MomentumGate-v1:
  n_timesteps: 24000
  policy: MultiInputPolicy
  subgoal_budget: null
  delta_t_max: 50.0
  learner_kwargs:
    buffer_size: 100000
    batch_size: 256
    learning_rate: 1.0e-3
    gradient_steps: 0.5
    policy_kwargs: {net_arch: [64, 64]}
  low_kwargs: {gamma: 0.99}
  high_kwargs: {gamma: 0.97, hindsight_sampling: transition}  # SB3's draw, as HITS_KWARGS
