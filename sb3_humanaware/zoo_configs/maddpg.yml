# MADDPG (ours, sb3_humanaware/maddpg/): per-agent centralised critics on each agent's own reward, on the
# PettingZoo view. The authors' MADDPG pieces: actor lr 3e-4, critic lr 1e-3, batch 512; the rest is ours.
default: &defaults
  n_timesteps: !!float 2.4e6
  actor_learning_rate: !!float 3e-4
  critic_learning_rate: !!float 1e-3
  buffer_size: 1000000
  batch_size: 512
  gamma: 0.99
  tau: 0.01
  noise_std: 0.1
  learning_starts: 10000
  train_freq: 2
  env_kwargs:
    preference: setting1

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
