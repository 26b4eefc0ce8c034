"""Where Drinking's physics time goes: cup and water variants, CPU time and seeded determinism.

``python benchmarks/drinking_cup.py --episodes 2`` builds Drinking (Jaco by default, ``--robot sawyer`` for the
robot whose lip pour delivers; ``--variants`` picks some) in several variants, runs the same seeds in each,
interleaved in one process, and prints CPU milliseconds per ``stepSimulation`` call, env steps per CPU-second
incl. reset, and whether the variant is seeded-deterministic (same seed, same trajectory on a fresh env and on one
with other episodes behind it; max abs difference of observations and rewards):

- ``today``: the shipped cup, a base plus one fixed link per primitive (two rings of 14 walls, bottom);
- ``cone``: the former tapered cup, one ring of 14 walls (``tools.cup(profile="cone")``);
- ``today without rolling friction``: today's cup with the reference's rolling friction, 0;
- ``walls8``: today's with 8 walls per ring;
- ``compound``: the cone cup's 15 primitives in one compound shape on the base (no links);
- ``compound rigid``: that compound cup as a rigid (maximal-coordinate) body;
- ``compound rigid, rigid water``: and the 64 particles rigid bodies too;
- ``no water``: today's cup with a single particle (the scene's cost without water).
"""
from __future__ import annotations

import argparse
import time
from typing import Callable

import humanaware_envs  # noqa: F401
import numpy as np
import pybullet as p
from env_speed import PhysicsClock  # benchmarks/ is on the path when run as a script
from humanaware_envs.bodies import tools
from humanaware_envs.particles import Particles
from humanaware_envs.registration import EPISODE_STEPS
from humanaware_envs.scripted import ScriptedDrinker
from humanaware_envs.tasks.delivery import DrinkingEnv
from humanaware_envs.world import FRAME_SKIP


def compound_cup(client: int, rigid: bool) -> int:
    """The one-ring cone cup's primitives as one compound shape on a single body (today's two rings have more
    parts than a compound shape holds)."""
    boxes, bottom = tools.cup_parts(profile="cone")
    if len(boxes) + len(bottom) > tools.MAX_PARTS:  # PyBullet's compound arrays crash beyond that
        raise ValueError(f"a compound cup can have at most {tools.MAX_PARTS} parts")
    col = p.createCollisionShapeArray(
        [p.GEOM_BOX] * len(boxes) + [p.GEOM_CYLINDER] * len(bottom),
        radii=[0.0] * len(boxes) + [c[0] for c in bottom],
        halfExtents=[b[0] for b in boxes] + [(0.0, 0.0, 0.0)] * len(bottom),
        lengths=[0.0] * len(boxes) + [c[1] for c in bottom],
        collisionFramePositions=[b[1] for b in boxes] + [c[2] for c in bottom],
        collisionFrameOrientations=[b[2] for b in boxes] + [(0.0, 0.0, 0.0, 1.0)] * len(bottom),
        physicsClientId=client)
    return p.createMultiBody(1.0, col, -1, useMaximalCoordinates=rigid, physicsClientId=client)


def variant(build_tool: Callable[[int], int] | None = None, rigid_water: bool = False,
            per_axis: int | None = None) -> type[DrinkingEnv]:
    """A DrinkingEnv subclass with another tool builder or particle set."""
    class Variant(DrinkingEnv):
        particles_per_axis = per_axis or DrinkingEnv.particles_per_axis

        def _build_tool(self) -> int:
            return build_tool(self.client) if build_tool else super()._build_tool()

        def _build_task_objects(self) -> None:
            self.particles = Particles(self.world, self.particles_per_axis, self.lattice_origin,
                                       maximal_coordinates=rigid_water)
    return Variant


VARIANTS: dict[str, type[DrinkingEnv]] = {
    "today": DrinkingEnv,
    "cone": variant(lambda c: tools.cup(c, profile="cone")),
    "today without rolling friction": variant(lambda c: tools.cup(c, rolling_friction=0.0)),
    "walls8": variant(lambda c: tools.cup(c, n_walls=8)),
    "compound": variant(lambda c: compound_cup(c, rigid=False)),
    "compound rigid": variant(lambda c: compound_cup(c, rigid=True)),
    "compound rigid, rigid water": variant(lambda c: compound_cup(c, rigid=True), rigid_water=True),
    "no water": variant(per_axis=1),
}


def _make(cls: type[DrinkingEnv], robot: str) -> DrinkingEnv:
    return cls(robot=robot, impairment="none", terminate_on_success=False)


def episode(env: DrinkingEnv, seed: int, steps: int = EPISODE_STEPS) -> tuple[np.ndarray, float]:
    """(trajectory, env CPU seconds incl. reset) of one scripted episode."""
    cpu = time.process_time()
    obs, _ = env.reset(seed=seed)
    seconds = time.process_time() - cpu
    robot = ScriptedDrinker(env)
    rows = []
    for _ in range(steps):
        action = robot()
        cpu = time.process_time()
        obs, reward, _, _, info = env.step(action)
        seconds += time.process_time() - cpu
        rows.append(np.concatenate([obs["robot"], obs["human"], [reward, info["task_progress"]]]))
    return np.array(rows), seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=2)
    parser.add_argument("--robot", default="jaco", help="jaco (the table's) or sawyer, whose lip pour delivers")
    parser.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    args = parser.parse_args()
    # (timed, fresh for determinism)
    envs = {name: (_make(VARIANTS[name], args.robot), _make(VARIANTS[name], args.robot)) for name in args.variants}
    cpu = dict.fromkeys(envs, 0.0)
    physics = dict.fromkeys(envs, 0.0)
    traces: dict[str, list[np.ndarray]] = {name: [] for name in envs}
    for seed in range(args.episodes):
        for name, (env, _) in envs.items():
            with PhysicsClock() as clock:
                trace, seconds = episode(env, seed)
            physics[name] += clock.seconds
            cpu[name] += seconds
            traces[name].append(trace)
    print("| variant | CPU ms per stepSimulation | env steps per CPU-s incl. reset | water in mouth per episode "
          "| seeded-deterministic (max abs diff) |")
    print("|---|---|---|---|---|")
    for name, (env, fresh) in envs.items():
        replay, _ = episode(fresh, args.episodes - 1)  # fresh env vs the timed env's last episode
        diff = float(np.abs(replay - traces[name][-1]).max())
        mouth = [int(t[-1, -1]) for t in traces[name]]
        steps = args.episodes * EPISODE_STEPS
        calls = args.episodes * (env.settle_steps + FRAME_SKIP * EPISODE_STEPS)
        print(f"| {name} | {1e3 * physics[name] / calls:.2f} | {steps / cpu[name]:.1f} | "
              f"{mouth} | {'yes' if diff == 0 else 'no'} ({diff:.1e}) |", flush=True)
        env.close()
        fresh.close()


if __name__ == "__main__":
    main()
