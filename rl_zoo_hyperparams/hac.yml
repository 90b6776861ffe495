# HAC (sb3_hits.HAC) hyperparameters in rl-zoo's format, one entry per environment of sb3_hits_envs.
#
#   n_levels          levels of the hierarchy (the paper uses 2)
#   subgoal_budget    subgoals the top level emits per episode; each level below gets H = (T / budget) actions
#                     per subgoal unless max_actions says otherwise
#   learner_kwargs    what every level shares; level_kwargs: one dict per level, lowest first
#   time_in_subgoal   HAC+time (PlatformsTime-v1)
# Values are the authors' tuned HAC configurations (RELEASED_CONFIGS §3) where they exist; entries marked
# "not tuned" start from the HiTS values of the same env. Every entry uses HAC's defaults otherwise: γ 0.99 below
# the top and 0.97 at the top, testing penalty minus the tested level's own budget, hindsight goals from strictly
# later transitions drawn as stored copies (hindsight_sampling: copies). The paper's entries keep the levels
# stochastic while a subgoal is tested (deterministic_testing: false), as the released code that produced the
# paper's HAC numbers did; HAC's own default is deterministic, as the paper describes.
# Override any value on the command line, e.g. `-params level_1.ent_coef:0.5 tau:0.01`.

Platforms-v1:
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 10
  learner_kwargs:
    learning_rate: 1.436e-4
    tau: 0.0124
    batch_size: 1024
    gradient_steps: 0.5
    learning_starts: 20000
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {buffer_size: 5000000, ent_coef: 0.0046}
    - {ent_coef: 1.69}

# Platforms on the original's Box2D physics (a twin of Platforms-v1 to compare the engines).
PlatformsBox2D-v1:  # the values of HAC on Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 10
  learner_kwargs:
    learning_rate: 1.436e-4
    tau: 0.0124
    batch_size: 1024
    gradient_steps: 0.5
    learning_starts: 20000
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {buffer_size: 5000000, ent_coef: 0.0046}
    - {ent_coef: 1.69}

# HAC+time: the subgoal gets a desired time (the observation's last entry is the episode time).
PlatformsTime-v1:  # not tuned: the values of HAC on Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 10
  time_in_subgoal: true
  learner_kwargs:
    learning_rate: 1.436e-4
    tau: 0.0124
    batch_size: 1024
    gradient_steps: 0.5
    learning_starts: 20000
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {buffer_size: 5000000, ent_coef: 0.0046}
    - {ent_coef: 1.69}

Drawbridge-v1:
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 5
  learner_kwargs:
    learning_rate: 2.147e-4
    tau: 0.20307
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 0
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: 0.001009, n_sampled_goal: 4}
    - {ent_coef: auto, target_entropy: -0.04568}

Tennis2D-v1:
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 8
  learner_kwargs:
    learning_rate: 6.913e-5
    tau: 6.278e-4
    batch_size: 1024
    gradient_steps: 0.1
    learning_starts: 20000  # not given
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {buffer_size: 20000000, ent_coef: 2.905e-4}
    - {ent_coef: auto_0.368, target_entropy: -10.018}

# Tennis2D on the original's Box2D physics (a twin of Tennis2D-v1 to compare the engines).
Tennis2DBox2D-v1:  # the values of HAC on Tennis2D-v1
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 8
  learner_kwargs:
    learning_rate: 6.913e-5
    tau: 6.278e-4
    batch_size: 1024
    gradient_steps: 0.1
    learning_starts: 20000  # not given
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {buffer_size: 20000000, ent_coef: 2.905e-4}
    - {ent_coef: auto_0.368, target_entropy: -10.018}

UR5Reacher-v1:
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 24
  max_actions: 25
  learner_kwargs:
    learning_rate: 4.332e-3
    tau: 0.01199
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 5000  # not given
    goal_selection_strategy: episode  # hindsight goals from the whole episode at both levels
    hindsight_sampling: transition
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {ent_coef: 0.02822}
    - {ent_coef: 0.4880}

# The plain critic gradient (squashed_critic_loss: mse): with the matching one 2 of 5 seeds (1 and 3) never
# succeeded to 1.5e5 steps (1.00, 0.00, 0.70, 0.00, 1.00 on the JAX learner), their higher level asking for subgoals
# the hanging pole reaches at once (benchmarks/results/PendulumHAC-v1/budget_hac.md); with the plain one both succeed.
PendulumHAC-v1:
  n_timesteps: !!float 1.5e5
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 27
  max_actions: 37
  learner_kwargs:
    learning_rate: 1.707e-3
    tau: 0.01698
    batch_size: 256
    gradient_steps: 1.0
    learning_starts: 5000  # not given
    squashed_critic_loss: mse
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: 9.59e-5, goal_selection_strategy: episode, hindsight_sampling: transition}
    - {ent_coef: 0.3715, gamma: 0.99}

# The released configuration (RELEASED_CONFIGS §3.4): per-level learning rates, 17 subgoals of at most 27 actions.
AntFourRooms-v1:
  n_timesteps: !!float 1.2e6
  policy: MultiInputPolicy
  n_levels: 2
  deterministic_testing: false
  subgoal_budget: 17
  max_actions: 27
  learner_kwargs:
    tau: 0.001710
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 10000  # not given
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {buffer_size: 1200000, learning_rate: 1.652e-3, ent_coef: 0.04873}
    # Released: α tuned towards -4.80 from log α = -5 (auto_0.00674 = e^-5), α's learning rate 1.29e-3.
    - {learning_rate: 1.291e-3, ent_coef: auto_0.00674, target_entropy: -4.80}

# Ball in cup maximises a return: the top level is rewarded with the env return minus c (paper Eq. 4), with an
# unsquashed critic.
BallInCup-v1:  # not tuned
  n_timesteps: !!float 3e5
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 20
  top_reward: return
  learner_kwargs:
    learning_rate: 3.0e-4
    tau: 0.005
    batch_size: 256
    gradient_steps: 0.5
    learning_starts: 5000
    ent_coef: auto
    policy_kwargs: {net_arch: [64, 64]}

MomentumGate-v1:  # not tuned: the project's small timing task, HiTS's settings
  n_timesteps: 24000
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 5
  learner_kwargs:
    buffer_size: 100000
    batch_size: 256
    learning_rate: 1.0e-3
    gradient_steps: 0.5
    policy_kwargs: {net_arch: [64, 64]}
