# TD3 on the misaligned reward with a co-trained (PPO) person. Fujimoto et al.'s stock settings
# (as the authors use them): 256-256 ReLU, lr 3e-4, batch 256, tau 0.005, policy delay 2, target noise 0.2 clipped
# at 0.5, exploration noise 0.1, 25k random warm-up steps, 1M replay.
default: &defaults
  n_timesteps: !!float 2.4e6
  policy: MlpPolicy
  learning_rate: !!float 3e-4
  buffer_size: 1000000
  learning_starts: 25000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[256, 256])"
  env_kwargs:
    preference: setting1
  env_wrapper:
    - sb3_humanaware.HumanInTheLoop:
        human: co-trained
        reward_mode: misaligned
        history_length: 0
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
