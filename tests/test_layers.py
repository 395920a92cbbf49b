"""The package's layers, read from the source: every import runs down, never up.

- the core, jax_mario/*.py (environment, preprocessing, networks, learner, replay, the training
  loop, config, run directory, checkpoints, the train and evaluate commands), imports only the core;
- analysis/ (figures, diagnostics, the statistics of a run's logs) reads finished runs: the core
  and itself, and loads no JAX;
- bench/ (benchmarks) and experiments/ (sweeps, grids, comparisons over runs) stand on the core
  and analysis, and not on each other;
- the pure math (learner, networks, exploration, schedules, variants, batch) imports nothing of
  the package but itself: no game, no loop, no config;
- no module imports another's private (underscored) names;
- bin/ scripts import one entry point and call it.

Every import counts, those inside functions too: a lazy import is still a dependency. The check is
on the source (ast), so it costs nothing and names the offending line.
"""

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "jax_mario"

# What each layer may import of the package (its own layer always included).
ALLOWED = {
    "core": {"core"},
    "analysis": {"core", "analysis"},
    "bench": {"core", "analysis", "bench"},
    "experiments": {"core", "analysis", "experiments"},
}
PURE_MATH = {"jax_mario.replay.batch", "jax_mario.learner.networks", "jax_mario.learner.updates", "jax_mario.learner.policy",
             "jax_mario.learner.schedules", "jax_mario.variants"}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer(module: str) -> str:
    """``jax_mario.cli.bench`` -> bench; ``jax_mario.envs.mario``, ``jax_mario`` -> core."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and (PACKAGE / parts[1]).is_dir() else "core"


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


def test_every_folder_of_the_package_has_a_rule():
    folders = {p.parent.name for p in PACKAGE.glob("*/__init__.py")}
    assert folders | {"core"} == set(ALLOWED), "a new folder needs its rule in ALLOWED (and the docstring)"


def test_no_import_runs_up_the_layers():
    wrong = []
    for path, module in package_modules():
        source_layer = layer(module)
        for line, target, _ in imports(path.read_text(), module, path.name == "__init__.py"):
            if layer(target) not in ALLOWED[source_layer]:
                wrong.append(f"{path.relative_to(ROOT)}:{line}: {source_layer} imports {target} ({layer(target)})")
    assert wrong == []


def test_the_pure_math_imports_nothing_of_the_game_or_the_loop():
    wrong = []
    for path, module in package_modules():
        if module in PURE_MATH:
            wrong += [f"{path.relative_to(ROOT)}:{line}: {target}"
                      for line, target, _ in imports(path.read_text(), module) if target not in PURE_MATH]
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
    """A script imports its entry point from the package and calls it; the code is in jax_mario."""
    for path in sorted((ROOT / "bin").glob("*.py")):
        tree = ast.parse(path.read_text())
        defined = [n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))]
        entries = [n for n in tree.body if isinstance(n, ast.ImportFrom) and n.module.startswith("jax_mario")]
        assert not defined and len(entries) == 1 and len(entries[0].names) == 1, path.name


def test_the_checker_sees_an_upward_import():
    """The rules above bite: a core module importing the analysis layer, inside a function, is caught."""
    bad = "def f():\n    from jax_mario.analysis.plot import figure1\n    from jax_mario import rundir\n"
    found = [(target, layer(target)) for _, target, _ in imports(bad, "jax_mario.training.trainer")]
    assert found == [("jax_mario.analysis.plot", "analysis"), ("jax_mario.storage.rundir", "core")]
    assert "analysis" not in ALLOWED[layer("jax_mario.training.trainer")]
    relative = list(imports("from ..analysis import plot\nfrom . import runs\n", "jax_mario.cli.bench"))
    assert [t for _, t, _ in relative] == ["jax_mario.analysis.plot", "jax_mario.bench.runs"]


def test_importing_the_learner_loads_neither_the_game_nor_the_config():
    """A fresh interpreter: the pure math brings JAX and Flax, and nothing of the emulator or the loop."""
    code = ("import sys, jax_mario.learner.updates, jax_mario.learner.policy\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('nes_py', 'gym_super_mario_bros', 'cv2')"
            " or m in ('jax_mario.envs.mario', 'jax_mario.config', 'jax_mario.training.trainer')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_analysis_layer_loads_no_jax():
    """Reading finished runs (figures, diagnostics, their statistics) starts no JAX, as compare.py's reading does."""
    modules = sorted(module_name(p) for p in (PACKAGE / "analysis").glob("*.py"))
    code = ("import sys\n" + "".join(f"import {m}\n" for m in modules)
            + "print(sorted({m.split('.')[0] for m in sys.modules} & {'jax', 'jaxlib', 'flax', 'optax'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
