"""The package's shape: an acyclic import graph with few floors, small modules, a small public namespace."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

import sb3_humanaware

ROOT = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("import_graph", ROOT / "benchmarks" / "import_graph.py")
import_graph = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(import_graph)


def test_the_import_graph_is_acyclic_with_few_floors_and_small_modules():
    edges, lines = import_graph.graph(ROOT / "sb3_humanaware")
    levels = import_graph.floors(edges)  # raises on a cycle
    assert max(levels.values()) + 1 <= 12
    assert max(lines.values()) <= 600, max(lines, key=lines.get)
    assert levels["sb3_humanaware.humanaware_ppo.settings"] == 0  # the options depend on nothing of ours


def test_a_cycle_is_named(tmp_path):
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "a.py").write_text("from pkg.b import x\n")
    (package / "b.py").write_text("from pkg.a import y\n")
    edges, _ = import_graph.graph(package)
    with pytest.raises(ValueError, match=r"import cycle: pkg\.(a|b) -> pkg\.(a|b) -> pkg\.(a|b)"):
        import_graph.floors(edges)


def test_the_top_level_namespace_holds_what_a_user_imports():
    assert set(sb3_humanaware.__all__) == {
        "HumanAwarePPO", "MADDPG", "HumanInTheLoop", "make_human_vec_env", "BatchedHuman", "HumanCoTraining",
        "RobotVecNormalize", "HumanPolicy", "CoTrainedHuman", "FrozenHuman", "ScriptedHuman", "StillHuman",
        "make_human", "__version__",
    }
