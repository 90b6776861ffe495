# HAC (sb3_hits.HAC) hyperparameters in rl-zoo's format, one entry per environment of sb3_hits_envs.
#
#   n_levels          levels of the hierarchy (the paper uses 2)
#   subgoal_budget    subgoals the top level emits per episode; each level below gets H = (T / budget) actions
#                     per subgoal (the T / budget of HiTS on the same env)
#   learner_kwargs    what every level shares; level_kwargs: one dict per level, lowest first
#   time_in_subgoal   HAC+time (PlatformsTime-v1)
# The paper tuned HAC on Platforms only (SPEC §5); the other entries start from the HiTS values of the same env
# and are marked "not tuned". The discount 0.98 (HAC's default) is not tuned either.
# Override any value on the command line, e.g. `-params level_1.ent_coef:0.5 tau:0.01`.

Platforms-v1:
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 10
  learner_kwargs:
    learning_rate: 1.436e-4
    tau: 0.0124
    batch_size: 1024
    gradient_steps: 0.5
    learning_starts: 20000
    gamma: 0.98  # not tuned
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: 0.0046}
    - {ent_coef: 1.69}

# Platforms on the original's Box2D physics (a twin of Platforms-v1 to compare the engines).
PlatformsBox2D-v1:  # the values of HAC on Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 10
  learner_kwargs:
    learning_rate: 1.436e-4
    tau: 0.0124
    batch_size: 1024
    gradient_steps: 0.5
    learning_starts: 20000
    gamma: 0.98  # not tuned
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: 0.0046}
    - {ent_coef: 1.69}

# HAC+time: the subgoal gets a desired time (the observation's last entry is the episode time).
PlatformsTime-v1:  # not tuned: the values of HAC on Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 10
  time_in_subgoal: true
  learner_kwargs:
    learning_rate: 1.436e-4
    tau: 0.0124
    batch_size: 1024
    gradient_steps: 0.5
    learning_starts: 20000
    gamma: 0.98
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: 0.0046}
    - {ent_coef: 1.69}

Drawbridge-v1:  # not tuned: HiTS's values on Drawbridge-v1
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 5
  learner_kwargs:
    learning_rate: 7.23e-5
    tau: 0.314
    batch_size: 256
    gradient_steps: 1.0
    learning_starts: 0
    gamma: 0.98
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: 0.0541}
    - {ent_coef: 0.0207}

Tennis2D-v1:  # not tuned: HiTS's values on Tennis2D-v1
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 8
  learner_kwargs:
    learning_rate: 5.68e-4
    tau: 8.9e-5
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 20000
    gamma: 0.98
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {ent_coef: auto, target_entropy: -3.0}
    - {ent_coef: auto}

# Tennis2D on the original's Box2D physics (a twin of Tennis2D-v1 to compare the engines).
Tennis2DBox2D-v1:  # the values of HAC on Tennis2D-v1
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 8
  learner_kwargs:
    learning_rate: 5.68e-4
    tau: 8.9e-5
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 20000
    gamma: 0.98
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {ent_coef: auto, target_entropy: -3.0}
    - {ent_coef: auto}

UR5Reacher-v1:  # not tuned: HiTS's values on UR5Reacher-v1
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 24
  learner_kwargs:
    learning_rate: 4.97e-4
    tau: 0.0273
    batch_size: 1024
    gradient_steps: 0.07
    learning_starts: 5000
    gamma: 0.98
    policy_kwargs: {net_arch: [64, 64, 64]}
  level_kwargs:
    - {ent_coef: 5.3e-4}
    - {ent_coef: auto}

PendulumHAC-v1:  # not tuned: HiTS's values on PendulumHAC-v1
  n_timesteps: !!float 1.5e5
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 22
  learner_kwargs:
    learning_rate: 6.44e-3
    tau: 0.0126
    batch_size: 256
    gradient_steps: 1.0
    learning_starts: 5000
    gamma: 0.98
    policy_kwargs: {net_arch: [32, 32]}
  level_kwargs:
    - {ent_coef: auto, target_entropy: -2.6}
    - {ent_coef: 2.525}

AntFourRooms-v1:  # not tuned
  n_timesteps: !!float 1.2e6
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 22
  learner_kwargs:
    learning_rate: 3.0e-4
    tau: 0.005
    batch_size: 1024
    gradient_steps: 0.1
    learning_starts: 10000
    gamma: 0.98
    ent_coef: auto
    policy_kwargs: {net_arch: [64, 64, 64]}

# Ball in cup maximises a return: the top level is rewarded with the summed env reward minus c (paper Eq. 4).
BallInCup-v1:  # not tuned
  n_timesteps: !!float 3e5
  policy: MultiInputPolicy
  n_levels: 2
  subgoal_budget: 20
  top_reward: summed
  learner_kwargs:
    learning_rate: 3.0e-4
    tau: 0.005
    batch_size: 256
    gradient_steps: 0.5
    learning_starts: 5000
    gamma: 0.98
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
    gamma: 0.98
    policy_kwargs: {net_arch: [64, 64]}
