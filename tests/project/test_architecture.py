"""The package's import-layer contract (docs/architecture.md): each layer imports only the layers
below it, no module imports itself back through others, and an import inside a function says why."""
import ast
from pathlib import Path

import pytest
from helpers import ROOT

PACKAGE = ROOT / "dgmrl_sumo"
# bottom to top: the path of the data, env -> buffer -> agent -> driver -> rollout -> evaluation -> trainer -> report
# (a trainer measures its prior with the evaluation's statistics; campaigns run trainers and evaluations)
LAYERS = ["core", "sim", "scenarios", "observe", "envs", "models", "buffers", "agents", "drivers", "rollout",
          "evaluation", "training", "campaign", "report", "perf", "cli", "__main__"]


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> int:
    """The layer index of a dgmrl_sumo module; the package root sits above every layer."""
    parts = module.split(".")
    return len(LAYERS) if len(parts) == 1 else LAYERS.index(parts[1])


def package_imports(path: Path) -> list[tuple[str, int, bool, str]]:
    """(imported dgmrl_sumo module, line, inside a function, the source line) of one file."""
    source = path.read_text()
    lines = source.splitlines()
    tree = ast.parse(source)
    inner = {id(node) for fn in ast.walk(tree) if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef))
             for node in ast.walk(fn)}
    known = {module_name(p) for p in PACKAGE.rglob("*.py")}
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            targets = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in known else node.module
                       for a in node.names]
        elif isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            continue
        for target in dict.fromkeys(targets):
            out.append((target, node.lineno, id(node) in inner, lines[node.lineno - 1]))
    return out


FILES = sorted(PACKAGE.rglob("*.py"))


def test_every_package_folder_has_a_layer():
    folders = {p.relative_to(PACKAGE).parts[0] for p in FILES if len(p.relative_to(PACKAGE).parts) > 1}
    files = {p.stem for p in FILES if p.parent == PACKAGE and p.stem != "__init__"}
    assert folders | files <= set(LAYERS), f"give these a layer: {sorted((folders | files) - set(LAYERS))}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_only_lower_layers(path):
    me = module_name(path)
    upward = [f"line {line}: {target}" for target, line, _, _ in package_imports(path)
              if target.startswith("dgmrl_sumo.") and layer_of(target) > layer_of(me)]
    assert not upward, f"{me} ({LAYERS[layer_of(me)] if layer_of(me) < len(LAYERS) else 'root'}) imports a layer above it: {upward}"


def test_no_import_cycles():
    graph = {module_name(p): {t for t, _, _, _ in package_imports(p) if t.startswith("dgmrl_sumo")} for p in FILES}
    done, stack = set(), []

    def visit(node):
        if node in stack:
            cycle = stack[stack.index(node):] + [node]
            pytest.fail("import cycle: " + " -> ".join(cycle))
        if node in done or node not in graph:
            return
        stack.append(node)
        for nxt in sorted(graph[node]):
            if nxt != node and not (node == "dgmrl_sumo" or nxt == "dgmrl_sumo"):  # the root registers envs
                visit(nxt)
        stack.pop()
        done.add(node)

    for module in sorted(graph):
        visit(module)


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_inside_functions_say_why(path):
    silent = [f"line {line}: {text.strip()}" for _, line, inside, text in package_imports(path) + _other_imports(path)
              if inside and "#" not in text]
    assert not silent, "an import inside a function defers a heavy dependency and says so in a comment: " \
                       f"{silent}"


def _other_imports(path: Path) -> list[tuple[str, int, bool, str]]:
    """Imports of modules outside the package (numpy, torch, ...), in the same form as package_imports."""
    source = path.read_text()
    lines = source.splitlines()
    tree = ast.parse(source)
    out = []
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, (ast.Import, ast.ImportFrom)):
                    module = node.module if isinstance(node, ast.ImportFrom) else node.names[0].name
                    if module and not module.startswith("dgmrl_sumo"):
                        out.append((module, node.lineno, True, lines[node.lineno - 1]))
    return out


def test_this_contract_can_fail(tmp_path):
    """The checks above see an upward import and an uncommented one inside a function."""
    fake = PACKAGE / "core" / "example.py"  # only parsed, never written
    source = "import os\n\ndef f():\n    from dgmrl_sumo.training.base import BaseTrainer\n"
    probe = tmp_path / "example.py"
    probe.write_text(source)
    found = [f for f in package_imports(probe) if f[0].startswith("dgmrl_sumo")]
    assert found and found[0][0] == "dgmrl_sumo.training.base" and found[0][2] and "#" not in found[0][3]
    assert layer_of("dgmrl_sumo.training.base") > layer_of(module_name(fake))


def test_no_file_of_the_package_points_outside_the_repository():
    outside = [f"{p.relative_to(PACKAGE)}: {marker}" for p in FILES for marker in ("../shared", "/work/", "shared/paper")
               if marker in p.read_text()]
    assert not outside, outside
