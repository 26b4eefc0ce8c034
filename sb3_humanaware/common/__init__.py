"""What every algorithm shares: the person, the robot's view of the env, the vec-env stack, files."""
