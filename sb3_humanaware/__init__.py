"""Human-aware assistive robot learning on Stable-Baselines3."""
from pathlib import Path

import humanaware_envs  # noqa: F401  (registers the env ids)

__version__ = (Path(__file__).with_name("version.txt")).read_text().strip()
