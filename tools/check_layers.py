"""Check the import graph of the four layers: run ``python tools/check_layers.py`` from the checkout.

Every import of a module of ``assistive_marl`` < ``learners.rl`` < ``learners`` < ``populations`` <
``experiments`` (``learners.rl``, the generic RL plumbing, is a layer of its own below the rest of
``learners``), module-level and lazy (inside functions) alike, must point to the same layer or one below, and no
two modules may import each other through any chain (relative imports resolved; a package's
``__init__`` counts as a module). Prints each upward edge and each cycle, and exits 1 if there is any.
"""

from __future__ import annotations

import ast
import os
import sys

LAYERS = ("assistive_marl", "learners.rl", "learners", "populations", "experiments")
PACKAGES = ("assistive_marl", "learners", "populations", "experiments")  #: the folders read


def layer_of(module: str) -> int | None:
    """The rank of a module's layer (its longest layer prefix), None for a module outside the layers."""
    matches = [i for i, layer in enumerate(LAYERS) if module == layer or module.startswith(layer + ".")]
    return max(matches, key=lambda i: len(LAYERS[i])) if matches else None


def modules(root: str) -> dict[str, str]:
    """Module name -> path, for every .py file of the layers under ``root``."""
    found = {}
    for layer in PACKAGES:
        for folder, _, files in os.walk(os.path.join(root, layer)):
            for name in files:
                if name.endswith(".py"):
                    path = os.path.join(folder, name)
                    module = os.path.relpath(path, root)[:-3].replace(os.sep, ".")
                    found[module.removesuffix(".__init__")] = path
    return found


def imports(module: str, path: str) -> set[str]:
    """Every module name an import statement of the file names (``from a import b`` names a and a.b)."""
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(open(path, encoding="utf-8").read(), path)):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(parts + ([base] if base else []))
            names |= {base} | {f"{base}.{alias.name}" for alias in node.names}
    return names


def check(root: str) -> tuple[list[str], list[list[str]]]:
    """(upward edges, cycles) of the layers' import graph."""
    found = modules(root)
    graph: dict[str, set[str]] = {}
    upward = []
    for module, path in sorted(found.items()):
        targets = imports(module, path)
        own = layer_of(module)
        above = {t for t in targets if (layer_of(t) or -1) > own}
        for target in sorted(above):
            if not any(target.startswith(other + ".") for other in above):  # "from a import b" once, as a
                upward.append(f"{path}: imports {target}")
        graph[module] = {t for t in targets if t in found and t != module}
    cycles, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack)
        stack.pop()
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [])
    return upward, cycles


def main() -> int:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    upward, cycles = check(root)
    for edge in upward:
        print(f"upward import: {edge}")
    for cycle in cycles:
        print(f"cycle: {' -> '.join(cycle)}")
    print(f"{len(modules(root))} modules: {len(upward)} upward imports, {len(cycles)} cycles")
    return 1 if upward or cycles else 0


if __name__ == "__main__":
    sys.exit(main())
