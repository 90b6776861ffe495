# SAC+HER baseline (stable_baselines3.SAC with HerReplayBuffer) in rl-zoo's format, one entry per environment
# of sb3_hits_envs. SPEC §5 gives tuned values for Platforms and Drawbridge, RELEASED_CONFIGS §3.4 for
# AntFourRooms; "gradient steps per env step" g becomes SB3's train_freq / gradient_steps (g = 0.5: one gradient
# step every 2 env steps). The critic is SB3's ordinary one. The discount is not given by the paper: 0.99 is not
# tuned.

Platforms-v1:
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  buffer_size: 5000000  # the whole run's transitions
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 3.75e-4
  tau: 0.0078
  ent_coef: 0.00208
  batch_size: 1024
  train_freq: 2
  gradient_steps: 1
  learning_starts: 20000
  gamma: 0.99  # not tuned
  policy_kwargs: {net_arch: [32, 32]}

# Platforms on the original's Box2D physics (a twin of Platforms-v1 to compare the engines).
PlatformsBox2D-v1:  # the values of Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  buffer_size: 5000000  # the whole run's transitions
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 3.75e-4
  tau: 0.0078
  ent_coef: 0.00208
  batch_size: 1024
  train_freq: 2
  gradient_steps: 1
  learning_starts: 20000
  gamma: 0.99  # not tuned
  policy_kwargs: {net_arch: [32, 32]}

PlatformsTime-v1:  # not tuned: the values of Platforms-v1
  n_timesteps: !!float 5e6
  policy: MultiInputPolicy
  buffer_size: 5000000  # the whole run's transitions
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 3.75e-4
  tau: 0.0078
  ent_coef: 0.00208
  batch_size: 1024
  train_freq: 2
  gradient_steps: 1
  learning_starts: 20000
  gamma: 0.99
  policy_kwargs: {net_arch: [32, 32]}

Drawbridge-v1:
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 9.6e-3
  tau: 0.0098
  ent_coef: 0.684
  batch_size: 256
  train_freq: 1
  gradient_steps: 1
  learning_starts: 0
  gamma: 0.99  # not tuned
  policy_kwargs: {net_arch: [32, 32]}

Tennis2D-v1:  # not tuned: SB3's SAC defaults with the HiTS network and schedule of Tennis2D
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  buffer_size: 20000000  # the whole run's transitions
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 1, goal_selection_strategy: future}  # the released k
  learning_rate: 3.0e-4
  tau: 0.005
  ent_coef: auto_0.368
  batch_size: 1024
  train_freq: 14  # ≈ 0.07 gradient steps per env step
  gradient_steps: 1
  learning_starts: 20000
  gamma: 0.99
  policy_kwargs: {net_arch: [64, 64, 64]}

# Tennis2D on the original's Box2D physics (a twin of Tennis2D-v1 to compare the engines).
Tennis2DBox2D-v1:  # the values of Tennis2D-v1
  n_timesteps: !!float 2e7
  policy: MultiInputPolicy
  buffer_size: 20000000  # the whole run's transitions
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 1, goal_selection_strategy: future}  # the released k
  learning_rate: 3.0e-4
  tau: 0.005
  ent_coef: auto_0.368
  batch_size: 1024
  train_freq: 14  # ≈ 0.07 gradient steps per env step
  gradient_steps: 1
  learning_starts: 20000
  gamma: 0.99
  policy_kwargs: {net_arch: [64, 64, 64]}

UR5Reacher-v1:  # not tuned
  n_timesteps: !!float 5e5
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 3.0e-4
  tau: 0.005
  ent_coef: auto
  batch_size: 1024
  train_freq: 14
  gradient_steps: 1
  learning_starts: 5000
  gamma: 0.99
  policy_kwargs: {net_arch: [64, 64, 64]}

PendulumHAC-v1:  # not tuned
  n_timesteps: !!float 1.5e5
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 3.0e-4
  tau: 0.005
  ent_coef: auto
  batch_size: 256
  train_freq: 1
  gradient_steps: 1
  learning_starts: 5000
  gamma: 0.99
  policy_kwargs: {net_arch: [32, 32]}

# The released configuration (RELEASED_CONFIGS §3.4): α tuned towards -7.94 from log α = -1 (auto_0.368 = e^-1),
# with α's learning rate 2.40e-3 (SB3: the learning rate).
AntFourRooms-v1:
  n_timesteps: !!float 1.2e6
  policy: MultiInputPolicy
  buffer_size: 1200000  # the whole run's transitions
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 2.404e-3
  tau: 0.003290
  ent_coef: auto_0.368
  target_entropy: -7.94
  batch_size: 1024
  train_freq: 14  # ≈ 0.07 gradient steps per env step
  gradient_steps: 1
  learning_starts: 10000  # not given
  gamma: 0.99
  policy_kwargs: {net_arch: [64, 64, 64]}

BallInCup-v1:  # not tuned
  n_timesteps: !!float 3e5
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  learning_rate: 3.0e-4
  tau: 0.005
  ent_coef: auto
  batch_size: 256
  train_freq: 2
  gradient_steps: 1
  learning_starts: 5000
  gamma: 0.99
  policy_kwargs: {net_arch: [64, 64]}

MomentumGate-v1:  # not tuned: the project's small timing task
  n_timesteps: 24000
  policy: MultiInputPolicy
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: {n_sampled_goal: 3, goal_selection_strategy: future}
  buffer_size: 100000
  learning_rate: 1.0e-3
  batch_size: 256
  train_freq: 2
  gradient_steps: 1
  gamma: 0.99
  policy_kwargs: {net_arch: [64, 64]}
