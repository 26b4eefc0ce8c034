humanaware/FeedingSawyer-v0:
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 1
  n_steps: 4000
  batch_size: 250
  n_epochs: 10
  learning_rate: lin_3e-4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  normalize: true
  anticipation: true
  utility: true
  anticipation_kwargs:
    foresight: dynamic
    architecture: mlp
    interval: 5
  utility_kwargs:
    interval: 5
    feedback: replay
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
