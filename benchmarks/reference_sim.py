"""Access to the reference simulator (Assistive Gym 1.0 on stock PyBullet) for the fidelity scripts.

Run those scripts with the reference kit's Python (``../shared/reference-sim/README.md``: a venv with
gym 0.26.2, pybullet 3.2.7, numpy, scipy, plus gymnasium so that ``humanaware_envs`` imports), with
``AG_SRC`` set to the folder holding ``assistive_gym/``. ``humanaware_envs`` is this repository's ``envs/``
under its installed name: install the repository into that venv once, without its dependencies
(``../agvenv/bin/pip install --no-deps -e .``; ``PYTHONPATH=.`` alone reaches ``envs``, not ``humanaware_envs``). ``REFERENCE_SIM`` overrides the kit's folder (default ``../shared/reference-sim``
next to the repository).
"""
from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from typing import Any, Callable

REPO = Path(__file__).resolve().parents[1]
KIT = Path(os.environ.get("REFERENCE_SIM", REPO.parent / "shared" / "reference-sim"))
_ORIGINAL_BUILD: dict[str, Callable] = {}  # AG's build_assistive_env, before make_env wraps it


def load_harness() -> Any:
    """The kit's ``harness`` module (it patches pybullet for Assistive Gym); import it before AG."""
    if not (KIT / "harness.py").exists():
        raise SystemExit(f"no reference kit at {KIT} (set REFERENCE_SIM to the folder with harness.py)")
    if not os.environ.get("AG_SRC"):
        raise SystemExit("set AG_SRC to the folder that holds assistive_gym/ (Assistive Gym 1.0, commit fb799c3)")
    sys.path.insert(0, str(KIT))
    import harness  # noqa: E402

    return harness


def make_env(task: str, robot: str = "sawyer", gender: str = "male", impairment: str = "none",
             seed: int = 0, person: str = "static") -> Any:
    """A reset reference env with a fixed gender and impairment (AG draws both at random by default).

    ``person``: ``"static"``, AG's robot-only env (``DrinkingSawyerEnv``: the person is not controllable, every
    joint massless and rigid), or ``"controllable"``, its co-optimisation env (``DrinkingSawyerHumanEnv``: the
    task's joints, the head in Feeding and Drinking, carry mass and are driven by 1 N·m motors, as in ours); its
    ``step`` takes and returns dicts keyed ``robot`` and ``human``.
    """
    if person not in ("static", "controllable"):
        raise ValueError(f"person must be 'static' or 'controllable', got {person!r}")
    harness = load_harness()
    from assistive_gym.envs.env import AssistiveEnv

    build = _ORIGINAL_BUILD.setdefault("build", AssistiveEnv.build_assistive_env)

    def build_with(self, furniture_type=None, fixed_human_base=True, *_ignored_impairment_and_gender):
        return build(self, furniture_type, fixed_human_base, impairment, gender)

    AssistiveEnv.build_assistive_env = build_with
    if person == "static":
        env = harness.make(task, robot)
    else:
        module, prefix = harness.TASKS[task]
        envs = importlib.import_module(f"assistive_gym.envs.{module}")
        env = getattr(envs, f"{prefix}{harness.ROBOTS[robot]}HumanEnv")()
    env.seed(seed)
    env.reset()
    return env


def locals_at_return(functions: list[Callable], call: Callable[[], Any]) -> tuple[Any, dict]:
    """Run ``call()`` and return (its result, {function name: its local variables when it returned})."""
    codes = {f.__code__: f.__name__ for f in functions}
    seen: dict[str, dict] = {}

    def profiler(frame, event, arg):
        if event == "return" and frame.f_code in codes:
            seen[codes[frame.f_code]] = dict(frame.f_locals)

    sys.setprofile(profiler)
    try:
        result = call()
    finally:
        sys.setprofile(None)
    return result, seen
