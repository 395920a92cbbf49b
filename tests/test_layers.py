"""The package's parts and their layers, read from the source: every import runs down, never up, and
no module reaches itself again through its imports.

- Each folder of jax_mario/ is a part (envs, learner, replay, starts, demo, storage, playback,
  training, analysis, bench, experiments, cli); config.py and presets.py are the settings every
  part may read; ``jax_mario/__init__.py`` is the package's face and may name anything (lazily).
- ALLOWED says which parts a part may import; it is itself a graph without a cycle (tested), so
  the parts stand in layers: the settings, then the game, the learner, replay and the starting
  states, then storage, the demonstration and playback, then training, and the command lines on top.
- The import graph of the modules has no cycle (tested, with a planted one shown to be caught):
  a lazy import inside a function is still an import, and a circle hidden in one is still a circle.
- The pure math (learner/) imports nothing of the package but itself and the batch it is handed:
  no game, no loop, no config.
- No module imports another's private (underscored) names; bin/ scripts import one entry point.

Every import counts, those inside functions too. The check is on the source (ast), so it costs
nothing and names the offending line.
"""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jax_mario"

SETTINGS = "settings"  # config.py and presets.py
FACE = "face"  # jax_mario/__init__.py
# What each part may import of the package (its own part and the settings always included).
ALLOWED = {
    SETTINGS: set(),
    "envs": set(),
    "learner": {"replay"},  # the Batch it is handed, and nothing else of replay (PURE_MATH below)
    "replay": set(),
    "starts": set(),
    "storage": {"learner"},  # params files are the learner's networks
    "demo": {"envs", "storage"},
    "playback": {"envs", "learner", "storage"},
    "training": {"envs", "learner", "replay", "starts", "demo", "storage", "playback"},
    "analysis": {"envs", "demo", "storage"},  # reads finished runs, the level strip from the search; no JAX
    "bench": {"envs", "learner", "replay", "starts", "demo", "storage", "playback", "training", "analysis"},
    "experiments": {"storage", "training", "analysis"},
    "cli": {"envs", "learner", "replay", "starts", "demo", "storage", "playback", "training", "analysis", "bench",
            "experiments"},
}
PURE_MATH = {"jax_mario.learner", "jax_mario.replay.batch"}  # prefixes the learner's modules may import


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def part(module: str) -> str:
    """``jax_mario.cli.bench`` -> cli; ``jax_mario.config`` -> settings; ``jax_mario`` -> face."""
    parts = module.split(".")
    if len(parts) == 1:
        return FACE
    return parts[1] if (PACKAGE / parts[1]).is_dir() else SETTINGS


def is_module(module: str) -> bool:
    path = ROOT.joinpath(*module.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def imports(source: str, module: str, is_package: bool = False):
    """(line, imported module, imported name or None) for every import of jax_mario in ``source``,
    at any depth; ``from jax_mario.bench import throughput`` is of the module jax_mario.bench.throughput."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "jax_mario":
                    yield node.lineno, alias.name, None
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the module's own package up
                package = module.split(".") if is_package else module.split(".")[:-1]
                base = ".".join(package[:len(package) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] != "jax_mario":
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                yield (node.lineno, sub, None) if is_module(sub) else (node.lineno, base, alias.name)


def package_modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, module_name(path)


def import_graph() -> dict[str, set[str]]:
    """Module -> the package's modules it imports (a package's __init__ counts as the package)."""
    return {module: {target for _, target, _ in imports(path.read_text(), module, path.name == "__init__.py")}
            - {module} for path, module in package_modules()}


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as [a, b, ..., a], or None: a depth-first search that meets a node still
    on its own path has gone round a circle."""
    state, path = {}, []  # state: 1 on the current path, 2 done

    def visit(node):
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state and (found := visit(nxt)):
                return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state and (found := visit(node)):
            return found
    return None


def test_every_part_of_the_package_has_a_rule():
    folders = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert folders | {SETTINGS} == set(ALLOWED), "a new folder needs its rule in ALLOWED (and the docstring)"
    settings = {module_name(p) for p in PACKAGE.glob("*.py")} - {"jax_mario"}
    assert settings == {"jax_mario.config", "jax_mario.presets"}, "a module at the top is a part: give it a folder"


def test_the_parts_stand_in_layers():
    """The rules themselves have no circle: some order of the parts has every import running down it."""
    assert find_cycle({a: set(b) for a, b in ALLOWED.items()}) is None


def test_no_import_runs_up_the_layers():
    wrong = []
    for path, module in package_modules():
        source = part(module)
        if source == FACE:
            continue
        for line, target, _ in imports(path.read_text(), module, path.name == "__init__.py"):
            if part(target) not in ALLOWED[source] | {source, SETTINGS}:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {source} imports {target} ({part(target)})")
    assert wrong == []


def test_the_settings_import_nothing_else_of_the_package():
    """Reading a config names no part of the game, the loop or JAX: config.py and presets.py import only each other."""
    wrong = [f"{path.relative_to(ROOT)}:{line}: {target}" for path, module in package_modules()
             if part(module) == SETTINGS
             for line, target, _ in imports(path.read_text(), module) if part(target) != SETTINGS]
    assert wrong == []


def test_no_module_reaches_itself_through_its_imports():
    assert find_cycle(import_graph()) is None


def test_the_cycle_finder_catches_a_planted_circle():
    """A circle hidden in a function-level import, as cli <-> model once was, is found, with its path."""
    graph = import_graph()
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    graph["jax_mario.storage.rundir"] = graph["jax_mario.storage.rundir"] | {"jax_mario.cli.train"}
    cycle = find_cycle(graph)
    assert cycle is not None and cycle[0] == cycle[-1]
    assert "jax_mario.cli.train" in cycle and "jax_mario.storage.rundir" in cycle
    planted = "def f():\n    from jax_mario.cli.train import train_main\n"
    assert [t for _, t, _ in imports(planted, "jax_mario.storage.rundir")] == ["jax_mario.cli.train"]


def test_the_pure_math_imports_nothing_of_the_game_or_the_loop():
    wrong = []
    for path, module in package_modules():
        if part(module) == "learner":
            wrong += [f"{path.relative_to(ROOT)}:{line}: {target}"
                      for line, target, _ in imports(path.read_text(), module, path.name == "__init__.py")
                      if not any(target == p or target.startswith(p + ".") for p in PURE_MATH)]
    assert wrong == []


def test_no_module_imports_another_ones_private_names():
    wrong = []
    for path in [*PACKAGE.rglob("*.py"), *(ROOT / "bin").glob("*.py")]:
        module = module_name(path)
        for line, target, name in imports(path.read_text(), module, path.name == "__init__.py"):
            private = name if name is not None else target.rsplit(".", 1)[-1]
            if private.startswith("_") and not private.startswith("__") and target != module:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {target}.{name or ''}")
    assert wrong == []


def test_bin_scripts_are_thin():
    """A script imports its entry point from the command lines (jax_mario.cli) and calls it."""
    for path in sorted((ROOT / "bin").glob("*.py")):
        tree = ast.parse(path.read_text())
        defined = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        entries = [n for n in tree.body if isinstance(n, ast.ImportFrom) and n.module.startswith("jax_mario")]
        assert not defined and len(entries) == 1 and len(entries[0].names) == 1, path.name
        assert entries[0].module.startswith("jax_mario.cli."), path.name


def test_the_checker_sees_an_upward_import():
    """The rules above bite: a training module importing the analysis part, inside a function, is caught."""
    bad = "def f():\n    from jax_mario.analysis.plot import figure1\n    from jax_mario.storage import rundir\n"
    found = [(target, part(target)) for _, target, _ in imports(bad, "jax_mario.training.trainer")]
    assert found == [("jax_mario.analysis.plot", "analysis"), ("jax_mario.storage.rundir", "storage")]
    assert "analysis" not in ALLOWED[part("jax_mario.training.trainer")]
    relative = list(imports("from ..analysis import plot\nfrom . import runs\n", "jax_mario.bench.learning"))
    assert [t for _, t, _ in relative] == ["jax_mario.analysis.plot", "jax_mario.bench.runs"]
    assert part("jax_mario.config") == SETTINGS and part("jax_mario") == FACE


def test_importing_the_learner_loads_neither_the_game_nor_the_config():
    """A fresh interpreter: the pure math brings JAX and Flax, and nothing of the emulator or the loop."""
    code = ("import sys, jax_mario.learner.updates, jax_mario.learner.policy, jax_mario.learner.ensemble\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('nes_py', 'gym_super_mario_bros', 'cv2')"
            " or m in ('jax_mario.envs.mario', 'jax_mario.config', 'jax_mario.training.trainer')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_analysis_part_loads_no_jax():
    """Reading finished runs (figures, diagnostics, their statistics) starts no JAX, as compare.py's reading does."""
    modules = sorted(module_name(p) for p in (PACKAGE / "analysis").glob("*.py"))
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
            + "print(sorted({m.split('.')[0] for m in sys.modules} & {'jax', 'jaxlib', 'flax', 'optax'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
