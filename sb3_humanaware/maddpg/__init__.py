"""MADDPG: the multi-agent baseline, per-agent centralised critics on the PettingZoo view."""
from sb3_humanaware.maddpg.maddpg import MADDPG

__all__ = ["MADDPG"]
