# PPO on the misaligned reward (task only), the robot's own observation, a co-trained person.
# The same PPO settings as humanaware_ppo.yml; the method's settings are the `paper` preset (ppo_paper.yml).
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-0.5)"
  env_kwargs:
    preference: setting1
  env_wrapper:
    - sb3_humanaware.HumanInTheLoop:
        human: batched
        reward_mode: misaligned
        history_length: 0
  vec_env_wrapper:
    - sb3_humanaware.BatchedHuman:
        human: co-trained
  callback:
    - sb3_humanaware.HumanCoTraining
    - sb3_humanaware.common.episode_metrics.EpisodeMetrics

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
