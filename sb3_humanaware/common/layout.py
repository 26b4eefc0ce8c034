"""Where things sit in the observations: the two-agent env's per-agent vectors and the robot's flat vector.

Two-agent env (``humanaware_envs``), per task, the joint readings inside each agent's observation:

=============  =====================  =====================
task           ``obs["robot"]``       ``obs["human"]``
=============  =====================  =====================
feeding        joints at 10:17 (7)    joints at 10:14 (4)
drinking       joints at 10:17 (7)    joints at 10:14 (4)
bed_bathing    joints at 7:14 (7)     joints at 7:17 (10)
=============  =====================  =====================

The robot's joints are wrapped to [-π, π) there (the env's observation convention); the human's are raw.

Robot observation of :class:`~sb3_humanaware.common.human_in_the_loop.HumanInTheLoop`, a flat ``float32`` vector::

    [ robot obs (R) | history: k frames × (n_robot_joints + n_human_joints), oldest first | episode step / T ]

Each history frame is ``[robot joint angles | human joint angles]`` as read from the two observations
above. Without history (``history=False``, what the paper's baselines saw) the vector is the robot obs alone.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TaskJoints:
    """Slices of the joint angles inside the two-agent env's robot and human observations."""

    robot: slice
    human: slice


TASK_JOINTS: dict[str, TaskJoints] = {
    "feeding": TaskJoints(robot=slice(10, 17), human=slice(10, 14)),
    "drinking": TaskJoints(robot=slice(10, 17), human=slice(10, 14)),
    "bed_bathing": TaskJoints(robot=slice(7, 14), human=slice(7, 17)),
}


def task_joints(task: str) -> TaskJoints:
    """The joint slices of a task.

    :param task: the env's ``task`` attribute (``feeding``, ``drinking`` or ``bed_bathing``).
    :return: where the robot's and the human's joint angles sit in their observations.
    """
    if task not in TASK_JOINTS:
        raise ValueError(f"unknown task {task!r}; valid tasks: {list(TASK_JOINTS)}")
    return TASK_JOINTS[task]


@dataclass(frozen=True)
class ObservationLayout:
    """Index layout of the robot's flat observation; build it from sizes alone (e.g. in a features extractor).

    :param robot_obs_size: length R of the two-agent env's robot observation.
    :param n_robot_joints: robot joints per history frame.
    :param n_human_joints: human joints per history frame.
    :param history_length: k, the number of frames (0: no history and no step entry).
    """

    robot_obs_size: int
    n_robot_joints: int
    n_human_joints: int
    history_length: int = 10

    def __post_init__(self) -> None:
        if self.history_length < 0:
            raise ValueError(f"history_length must be >= 0, got {self.history_length}")

    @property
    def has_history(self) -> bool:
        return self.history_length > 0

    @property
    def frame_size(self) -> int:
        """Entries per history frame."""
        return self.n_robot_joints + self.n_human_joints

    @property
    def robot(self) -> slice:
        """The two-agent env's robot observation."""
        return slice(0, self.robot_obs_size)

    @property
    def history(self) -> slice:
        """The flattened history, ``history_length × frame_size`` entries, oldest frame first (empty without history)."""
        return slice(self.robot_obs_size, self.robot_obs_size + self.history_length * self.frame_size)

    @property
    def step(self) -> slice:
        """The episode step divided by the episode length (empty without history)."""
        start = self.history.stop
        return slice(start, start + int(self.has_history))

    @property
    def size(self) -> int:
        return self.step.stop

    @property
    def frame_robot(self) -> slice:
        """The robot's joints inside one frame."""
        return slice(0, self.n_robot_joints)

    @property
    def frame_human(self) -> slice:
        """The human's joints inside one frame."""
        return slice(self.n_robot_joints, self.frame_size)

    def history_frames(self, observation: np.ndarray) -> np.ndarray:
        """Cut the history out of (a batch of) flat observations.

        :param observation: array (or tensor) of shape ``(..., size)``.
        :return: shape ``(..., history_length, frame_size)``, oldest frame first.
        """
        frames = observation[..., self.history]
        return frames.reshape(*frames.shape[:-1], self.history_length, self.frame_size)
