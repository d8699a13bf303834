"""Import cycles and upward imports between the modules of src/gaitspan, read with ast (nothing is imported).

    python notes/probes/import_graph.py [--src src/gaitspan]

Edges. Every ``import gaitspan.x`` / ``from gaitspan.x import y`` (relative imports resolved) is an edge from the
importing module to the imported one; ``from gaitspan.x import y`` points at the submodule ``gaitspan.x.y`` when
there is one, else at ``gaitspan.x`` (a package's ``__init__``). The implicit import of a module's parent
packages is not counted. An edge is

* module-level: executed when the module is imported (top level, class bodies, module-level if/try blocks);
* function-level: inside a function or method body, executed only when it runs (a deferred import);
* type-only: under ``if TYPE_CHECKING:``, never executed (listed, never counted).

(a) Cycles: strongly connected components of more than one module (or a module importing itself), first over
module-level edges only, then over module-level and function-level edges together; for each, its elementary
cycles (up to 50 per component) and, for the second graph, the function-level edges that close them.

(b) Upward imports: a module of a lower layer importing one of a higher layer. Layers, lowest first (a module's
layer is that of its first name below ``gaitspan``):

    0  errors, safe_io, assets, run_folder, log, gaitspan/__init__   utilities every layer may use
    1  config                                                   light dataclasses of the CLI (no torch, no MuJoCo)
    2  robots, sim                                              models and physics backends
    3  rewards, envs                                            reward terms and the batched envs
    4  policies, algos                                          actors, seeds, learners
    5  train                                                    runners, growth, baselines, checkpoints
    6  eval                                                     sweeps, metrics, figures, reports
    7  cli, commands, __main__                                  the command: parsing, dispatch, its checks and runs

Imports within one layer (robots <-> sim, rewards <-> envs, policies <-> algos) are not upward; cycles among
them are still cycles. Counts are printed first, then the offending edges as ``importer -> imported (line)``.
Exit code 0 always: this is a report, not a check.
"""

from __future__ import annotations

import argparse
import ast
import sys
from collections import defaultdict
from pathlib import Path

LAYERS: dict[str, int] = {
    "errors": 0, "safe_io": 0, "assets": 0, "run_folder": 0, "log": 0, "": 0,
    "config": 1,
    "robots": 2, "sim": 2,
    "rewards": 3, "envs": 3,
    "policies": 4, "algos": 4,
    "train": 5,
    "eval": 6,
    "cli": 7, "commands": 7, "__main__": 7,
}
MODULE, FUNCTION, TYPE_ONLY = "module", "function", "type-only"
MAX_CYCLES_PER_COMPONENT = 50


def module_names(src: Path) -> dict[str, Path]:
    """{dotted module name: file} of every .py under ``src`` (a package is named by its folder)."""
    root = src.parent
    names = {}
    for path in sorted(src.rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        names[".".join(parts)] = path
    return names


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")


def _imports(tree: ast.AST):
    """(node, kind) for every import statement, kind one of MODULE, FUNCTION, TYPE_ONLY."""
    def walk(node: ast.AST, kind: str):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                yield child, kind
            elif isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                yield from walk(child, FUNCTION if kind == MODULE else kind)
            elif isinstance(child, ast.If) and _is_type_checking(child.test):
                for stmt in child.body:
                    yield from walk(ast.Module(body=[stmt], type_ignores=[]), TYPE_ONLY)
                for stmt in child.orelse:
                    yield from walk(ast.Module(body=[stmt], type_ignores=[]), kind)
            else:
                yield from walk(child, kind)

    yield from walk(tree, MODULE)


def edges(src: Path) -> list[tuple[str, str, str, int]]:
    """(importer, imported, kind, line) for every import of one gaitspan module by another."""
    names = module_names(src)
    found = []
    for name, path in names.items():
        is_package = path.name == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
        for node, kind in _imports(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            else:
                if node.level:
                    base = package.split(".")
                    base = base[: len(base) - node.level + 1]
                    module = ".".join(base + ([node.module] if node.module else []))
                else:
                    module = node.module or ""
                targets = [f"{module}.{a.name}" if f"{module}.{a.name}" in names else module for a in node.names]
            for target in dict.fromkeys(targets):
                while target and target not in names:  # import gaitspan.x.y.z of a name: its module
                    target = target.rpartition(".")[0]
                if target and target != name:  # a gaitspan module (anything else is not in names)
                    found.append((name, target, kind, node.lineno))
    return found


def layer(module: str) -> int:
    parts = module.split(".")
    return LAYERS.get(parts[1] if len(parts) > 1 else "", 0)


def components(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node, or with a self loop (Tarjan, iterative)."""
    index, low, on_stack, stack, out, counter = {}, {}, set(), [], [], [0]
    nodes = sorted(set(graph) | {m for targets in graph.values() for m in targets})

    def strongconnect(start: str) -> None:
        work = [(start, iter(sorted(graph.get(start, ()))))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            node, children = work[-1]
            for child in children:
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                    break
                if child in on_stack:
                    low[node] = min(low[node], index[child])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    comp = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        comp.append(member)
                        if member == node:
                            break
                    if len(comp) > 1 or node in graph.get(node, ()):
                        out.append(sorted(comp))

    for node in nodes:
        if node not in index:
            strongconnect(node)
    return sorted(out)


def elementary_cycles(graph: dict[str, set[str]], comp: list[str]) -> list[list[str]]:
    """Elementary cycles within one component, each starting at its smallest module (at most the cap)."""
    members, cycles = set(comp), []
    for start in comp:
        path, stack = [start], [iter(sorted(graph.get(start, set()) & members))]
        while stack and len(cycles) < MAX_CYCLES_PER_COMPONENT:
            for child in stack[-1]:
                if child == start:
                    cycles.append(path + [start])
                elif child > start and child not in path:
                    path.append(child)
                    stack.append(iter(sorted(graph.get(child, set()) & members)))
                    break
            else:
                stack.pop()
                path.pop()
    return cycles


def report(src: Path) -> dict[str, int]:
    found = edges(src)
    by_kind = defaultdict(list)
    for edge in found:
        by_kind[edge[2]].append(edge)
    counts = {}
    where = {(a, b, k): line for a, b, k, line in sorted(found, key=lambda e: -e[3])}
    print(f"{len(module_names(src))} modules, {len(found)} import edges: {len(by_kind[MODULE])} module-level, "
          f"{len(by_kind[FUNCTION])} function-level, {len(by_kind[TYPE_ONLY])} type-only")

    for title, kinds in (("module-level imports", (MODULE,)),
                         ("module-level and function-level imports", (MODULE, FUNCTION))):
        graph = defaultdict(set)
        for a, b, k, _ in found:
            if k in kinds:
                graph[a].add(b)
        comps = components(graph)
        cycles = [c for comp in comps for c in elementary_cycles(graph, comp)]
        key = "cycles_module" if len(kinds) == 1 else "cycles_with_function"
        counts[key] = len(cycles)
        print(f"\n(a) import cycles over {title}: {len(cycles)} elementary cycles in {len(comps)} components")
        for cycle in cycles:
            steps = []
            for a, b in zip(cycle, cycle[1:]):
                kind = MODULE if (a, b, MODULE) in where else FUNCTION
                steps.append(f"{a} -> {b} ({kind} l.{where[(a, b, kind)]})")
            print("    " + ";  ".join(steps))

    for kind in (MODULE, FUNCTION):
        upward = sorted((a, b, line) for a, b, k, line in found if k == kind and layer(a) < layer(b))
        counts[f"upward_{kind}"] = len(upward)
        print(f"\n(b) upward {kind}-level imports: {len(upward)}")
        for a, b, line in upward:
            print(f"    {a} (layer {layer(a)}) -> {b} (layer {layer(b)})  l.{line}")
    if by_kind[TYPE_ONLY]:
        print("\ntype-only imports (not counted): " + ", ".join(f"{a} -> {b}" for a, b, _, _ in by_kind[TYPE_ONLY]))
    print("\nsummary: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", type=Path, default=Path(__file__).resolve().parents[2] / "src" / "gaitspan")
    report(parser.parse_args(argv).src)
    return 0


if __name__ == "__main__":
    sys.exit(main())
