# HumanAwarePPO's "paper" preset (--config paper): the method's settings, with the paper's passive,
# interaction-only inference (feedback: replay), no normalisation and a constant learning rate. rl-zoo format.
# PPO settings: the authors' 4000-step rollouts, gamma 0.99, GAE 0.95, clip 0.2, 64-64 tanh, log-std -0.5, with SB3
# minibatches (250 x 10 epochs) instead of 80 full-batch steps. Every key except the zoo's own is a HumanAwarePPO
# constructor argument.
default: &defaults
  n_timesteps: !!float 2.4e6
  policy: MlpPolicy
  n_envs: 2  # SubprocVecEnv workers (the zoo entry point picks them), the person batched above
  n_steps: 2000  # per env: 4000 steps per rollout in all, as the authors' code
  batch_size: 250
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  anticipation: true
  utility: true
  anticipation_kwargs:
    foresight: dynamic
    architecture: mlp
    interval: 5
  utility_kwargs:
    interval: 5
    feedback: replay  # the paper's passive, interaction-only inference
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
