"""The library's layers (minilib/__init__.py): a module imports only from the layers below it, or from its own package."""

import ast
from pathlib import Path

import pytest

MINILIB = Path(__file__).resolve().parents[1] / "minilib"
LAYERS = {
    "budget": 0,
    "seeding": 0,
    "memory": 0,
    "data": 0,
    "statistics": 0,
    "explanations": 0,
    "visits": 0,
    "envs": 1,
    "nets": 1,
    "normalize": 1,
    "ensemble": 2,
    "rewards": 3,
    "differentiable": 4,
    "ppo": 5,
    "explorers": 5,
    "experiments": 6,
    "plotting": 6,
    "checks": 6,
    "course": 6,
    "__main__": 7,
}


def _imported(path: Path) -> set[str]:
    """The top-level minilib modules that `path` imports."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "minilib":
            parts = node.module.split(".")
            found |= {parts[1]} if len(parts) > 1 else {alias.name for alias in node.names}
        elif isinstance(node, ast.Import):
            found |= {alias.name.split(".")[1] for alias in node.names if alias.name.startswith("minilib.")}
    return found


@pytest.mark.parametrize(
    "path",
    sorted(p for p in MINILIB.rglob("*.py") if p.name != "__init__.py" or p.parent != MINILIB),
    ids=lambda p: str(p.relative_to(MINILIB)),
)
def test_every_module_imports_only_from_the_layers_below_it(path):
    relative = path.relative_to(MINILIB)
    own = relative.parts[0] if len(relative.parts) > 1 else relative.stem
    assert own in LAYERS, f"{relative} is in no layer: add it to minilib/__init__.py's table and to LAYERS"
    upward = {name: LAYERS.get(name) for name in _imported(path) - {own} if LAYERS.get(name, 99) >= LAYERS[own]}
    assert not upward, f"{relative} (layer {LAYERS[own]}) imports from its own layer or above: {upward}"


# the experiments package in its own order, bottom to top: a module imports only the package's modules below it
EXPERIMENTS_ORDER = {
    "command": 0,
    "noisy_mnist": 0,
    "files": 0,
    "settings": 0,
    "sweep_task": 0,
    "checkpoints": 1,
    "manifest": 1,
    "rows_file": 1,
    "run_lock": 1,
    "store": 2,
    "finished": 3,
    "runs": 3,
    "random_agent": 4,
    "atari": 5,
    "minatar": 5,
    "noisy_tv": 5,
    "tabletop": 5,
    "causes": 6,
    "sweep": 8,
    "catalog": 7,
    "results": 8,
    "synthesis": 9,
    "results_text": 10,
}
EXPERIMENTS = MINILIB / "experiments"


def _package_modules_imported(path: Path) -> set[str]:
    """The modules of minilib.experiments that `path` imports, where the import statement stands (a function's too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module == "minilib.experiments":
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("minilib.experiments."):
            found.add(node.module.split(".")[2])
        elif isinstance(node, ast.Import):
            found |= {alias.name.split(".")[2] for alias in node.names if alias.name.startswith("minilib.experiments.")}
    return found


@pytest.mark.parametrize("path", sorted(EXPERIMENTS.glob("[!_]*.py")), ids=lambda p: p.stem)
def test_an_experiments_module_imports_only_the_packages_modules_below_it(path):
    assert path.stem in EXPERIMENTS_ORDER, f"{path.name} has no place in EXPERIMENTS_ORDER: add it there"
    upward = {name for name in _package_modules_imported(path) if EXPERIMENTS_ORDER[name] >= EXPERIMENTS_ORDER[path.stem]}
    assert not upward, f"experiments/{path.name} imports from its own level of the package or above: {upward}"


def test_every_module_that_declares_an_experiment_is_in_the_catalog():
    from minilib.experiments import catalog

    declaring = {p.stem for p in EXPERIMENTS.glob("[!_]*.py") if "\nEXPERIMENT = " in p.read_text()}
    assert declaring == {module.__name__.rsplit(".", 1)[1] for module in catalog.EXPERIMENT_MODULES}
