# HumanAwarePPO (anticipation + utility), rl-zoo format: the tuned preset (docs/humanaware_ppo.md).
# PPO settings: the authors' 4000-step rollouts, gamma 0.99, GAE 0.95, clip 0.2, 64-64 tanh, log-std -0.5, with SB3
# minibatches (250 x 10 epochs) instead of 80 full-batch steps; VecNormalize and a linear learning-rate schedule from
# the preset study. The method's own settings are the `paper` preset (humanaware_ppo_paper.yml, --config paper).
# Every key except the zoo's own is a HumanAwarePPO constructor argument.
default: &defaults
  n_timesteps: !!float 2.4e6
  policy: MlpPolicy
  n_envs: 2  # SubprocVecEnv workers (the zoo entry point picks them), the person batched above
  n_steps: 2000  # per env: 4000 steps per rollout in all, as the authors' code
  batch_size: 250
  n_epochs: 10
  # annealed linearly to 0 over n_timesteps (rl-zoo's lin_ schedule; the preset study in docs/benchmarks.md):
  # the same PPO settings in ppo, ppo_coopt and humanaware_ppo, so that they compare fairly
  learning_rate: lin_3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  # the preset study (docs/benchmarks.md): VecNormalize of the robot's observation and reward; on our envs the
  # zoo scales the robot's own observation only (RobotVecNormalize), and eval/video/enjoy reuse the statistics
  normalize: true
  anticipation: true
  utility: true
  anticipation_kwargs:
    foresight: dynamic
    architecture: mlp
    interval: 5
  utility_kwargs:
    interval: 5
    feedback: both  # demonstrations and the person's answers (docs/benchmarks.md); replay: the paper's passive inference
    merge: power
    merge_ratio: 1.0
    prior: nonnegative
    rationality: inferred
    preference_scale: 1.0
    preference_max_spread: 1.0
  env_kwargs:
    preference: setting1
  env_wrapper:
    - sb3_humanaware.HumanInTheLoop:
        human: batched
        reward_mode: estimated
        history_length: 10
  vec_env_wrapper:
    - sb3_humanaware.BatchedHuman:
        human: co-trained

humanaware/FeedingSawyer-v0: *defaults
humanaware/FeedingJaco-v0: *defaults
humanaware/FeedingBaxter-v0: *defaults
humanaware/FeedingPR2-v0: *defaults
humanaware/FeedingPanda-v0: *defaults
humanaware/DrinkingSawyer-v0: *defaults
humanaware/DrinkingJaco-v0: *defaults
humanaware/DrinkingBaxter-v0: *defaults
humanaware/DrinkingPR2-v0: *defaults
humanaware/DrinkingPanda-v0: *defaults
humanaware/BedBathingSawyer-v0: *defaults
humanaware/BedBathingJaco-v0: *defaults
humanaware/BedBathingBaxter-v0: *defaults
humanaware/BedBathingPR2-v0: *defaults
humanaware/BedBathingPanda-v0: *defaults
