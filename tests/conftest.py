"""Shared test setup: the env ids are registered for every test module."""
import humanaware_envs  # noqa: F401
