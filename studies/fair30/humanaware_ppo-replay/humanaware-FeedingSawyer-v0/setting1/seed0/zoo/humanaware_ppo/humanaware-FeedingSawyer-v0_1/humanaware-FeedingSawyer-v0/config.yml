!!python/object/apply:collections.OrderedDict
- - - anticipation
    - true
  - - anticipation_kwargs
    - architecture: mlp
      foresight: dynamic
      interval: 5
  - - batch_size
    - 250
  - - clip_range
    - 0.2
  - - ent_coef
    - 0.0
  - - env_kwargs
    - preference: setting1
  - - env_wrapper
    - - sb3_humanaware.HumanInTheLoop:
          history_length: 10
          human: batched
          reward_mode: estimated
  - - gae_lambda
    - 0.95
  - - gamma
    - 0.99
  - - learning_rate
    - lin_3e-4
  - - n_envs
    - 1
  - - n_epochs
    - 10
  - - n_steps
    - 4000
  - - n_timesteps
    - 1000000
  - - normalize
    - true
  - - policy
    - MlpPolicy
  - - utility
    - true
  - - utility_kwargs
    - feedback: replay
      interval: 5
      merge: power
      merge_ratio: 1.0
      preference_max_spread: 1.0
      preference_scale: 1.0
      prior: nonnegative
      rationality: inferred
  - - vec_env_wrapper
    - - sb3_humanaware.BatchedHuman:
          human: co-trained
