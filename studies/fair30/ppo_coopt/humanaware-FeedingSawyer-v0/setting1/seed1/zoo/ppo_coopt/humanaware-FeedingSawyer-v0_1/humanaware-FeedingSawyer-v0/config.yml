!!python/object/apply:collections.OrderedDict
- - - batch_size
    - 250
  - - callback
    - - sb3_humanaware.HumanCoTraining:
          save_path: studies/fair30/ppo_coopt/humanaware-FeedingSawyer-v0/setting1/seed1/human.zip
      - sb3_humanaware.common.episode_metrics.EpisodeMetrics
  - - clip_range
    - 0.2
  - - ent_coef
    - 0.0
  - - env_kwargs
    - preference: setting1
  - - env_wrapper
    - - sb3_humanaware.HumanInTheLoop:
          history_length: 0
          human: batched
          reward_mode: coopt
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
  - - policy_kwargs
    - dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-0.5)
  - - vec_env_wrapper
    - - sb3_humanaware.BatchedHuman:
          human: co-trained
