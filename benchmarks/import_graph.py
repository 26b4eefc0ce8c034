"""The package's own import graph: modules, lines, floors (the longest chain of imports below a module), cycles.

    python benchmarks/import_graph.py [PACKAGE_DIR]      # default sb3_humanaware

Floor 0 imports no module of the package; a module's floor is one more than the highest floor it imports.
Imports inside functions count too (they are imports all the same). Prints a table and the number of floors.
"""
from __future__ import annotations

import argparse
import ast
from functools import lru_cache
from pathlib import Path


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, package: str, known: set[str]) -> set[str]:
    """The package's modules that ``path`` imports (``from a.b import c`` counts ``a.b.c`` when that is a module)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0 and node.module.split(".")[0] == package:
            for alias in node.names:
                child = f"{node.module}.{alias.name}"
                found.add(child if child in known else node.module)
        elif isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names if alias.name.split(".")[0] == package)
    return {name for name in found if name in known}


def graph(root: Path) -> tuple[dict[str, set[str]], dict[str, int]]:
    """Each module's imports of the package (itself and its own package excluded) and its line count."""
    paths = {module_name(p, root): p for p in sorted(root.rglob("*.py"))}
    edges = {m: imports(p, root.name, set(paths)) - {m} for m, p in paths.items()}
    for m in edges:  # a package's __init__ re-exports its children; a child importing a sibling is not a cycle
        edges[m] = {n for n in edges[m] if not (m.startswith(n + ".") and paths[n].name == "__init__.py")}
    return edges, {m: len(p.read_text().splitlines()) for m, p in paths.items()}


def floors(edges: dict[str, set[str]]) -> dict[str, int]:
    """Each module's floor; raises ValueError naming a cycle."""
    @lru_cache(maxsize=None)
    def floor(module: str, stack: tuple[str, ...] = ()) -> int:
        if module in stack:
            raise ValueError("import cycle: " + " -> ".join((*stack[stack.index(module):], module)))
        below = [floor(n, (*stack, module)) for n in edges[module]]
        return 1 + max(below) if below else 0
    return {m: floor(m) for m in edges}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("package", nargs="?", default=str(Path(__file__).resolve().parents[1] / "sb3_humanaware"))
    root = Path(parser.parse_args().package).resolve()
    edges, lines = graph(root)
    levels = floors(edges)
    print("| floor | module | lines |\n|---|---|---|")
    for module in sorted(edges, key=lambda m: (levels[m], m)):
        print(f"| {levels[module]} | {module} | {lines[module]} |")
    print(f"\n{len(edges)} modules, {sum(lines.values())} lines, {max(levels.values()) + 1} floors, "
          f"largest {max(lines, key=lines.get)} ({max(lines.values())} lines)")


if __name__ == "__main__":
    main()
