"""The README's Python blocks run as written (with a tiny budget), in a fresh interpreter, without a main guard."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
TINY = {r"\.learn\(\s*[\d_]+\s*\)": ".learn(128)",
        r'HumanAwarePPO\("MlpPolicy", ("[^"]+"), ': r'HumanAwarePPO("MlpPolicy", \1, n_steps=64, batch_size=64, n_epochs=1, '}


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_a_readme_block_runs_as_written(tmp_path, index):
    code = BLOCKS[index]
    for pattern, tiny in TINY.items():
        code = re.sub(pattern, tiny, code)
    done = subprocess.run([sys.executable, "-c", code] if index % 2 else [sys.executable, "-"], input=None if index % 2
                          else code, capture_output=True, text=True, cwd=tmp_path, timeout=600,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-3000:]
