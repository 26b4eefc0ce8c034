"""Experiments: runs on disk, rl-zoo configs and entry point, checkpoints, evaluation, tables, plots, the CLI."""
