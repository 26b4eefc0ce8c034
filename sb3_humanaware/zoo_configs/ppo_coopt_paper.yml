# The "paper" preset (--config paper): the method's PPO settings (no normalisation, constant learning rate).
# PPO co-opt (oracle): the robot gets the person's own reward, task + true preference. Not a fair
# baseline (it reads the hidden weights through its reward); it bounds what the method can reach.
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
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.Tanh, log_std_init=-0.5)"
  env_kwargs:
    preference: setting1
  env_wrapper:
    - sb3_humanaware.HumanInTheLoop:
        human: batched
        reward_mode: coopt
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
