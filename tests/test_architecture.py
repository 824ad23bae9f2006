"""The package's shape: folders are layers, imports point one way, no module imports itself round.

Every import in planquad/ is read from the source (lazy ones inside functions too)
and checked against the layer order of docs/architecture.md; the module graph must
have no cycle. Also: the data the code reads ships with the package.
"""

import ast
import pathlib

import pytest

from conftest import REPO

PACKAGE = REPO / "planquad"
# Lowest first: a module may import its own layer and those before it, never a later one.
LAYERS = ("errors", "version", "numerics", "factories", "files", "randoms", "printable", "vehicle", "reference", "controllers", "avionics", "sim", "logs",
          "scenario",
          "experiments", "gym", "viz", "cli", "")           # "": planquad/__init__.py, the public API
RANK = {"errors": 0, "version": 0, "numerics": 0, "factories": 0, "files": 0, "randoms": 0, "printable": 0,
        **{name: i for i, name in enumerate(LAYERS) if i >= 7},
        "api": len(LAYERS) - 1}     # planquad/api.py: the public API's implementation, beside __init__


def _modules() -> dict[str, pathlib.Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(REPO).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        found[name] = path
    return found


MODULES = _modules()


def _resolve(name: str) -> str:
    """The planquad module an import names: itself if it is one, else its package."""
    while name not in MODULES:
        name = name.rpartition(".")[0]
    return name


def _imports(module: str, path: pathlib.Path) -> list[tuple[str, int]]:
    """(imported planquad module, line) for every import in the file, at any depth."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(_resolve(a.name), node.lineno) for a in node.names if a.name.startswith("planquad")]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:                         # relative: from the file's package up
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            if not base.startswith("planquad"):
                continue
            for alias in node.names:              # `from planquad.sim import native` names a module
                target = f"{base}.{alias.name}"
                found.append((_resolve(target if target in MODULES else base), node.lineno))
    return found


GRAPH = {m: sorted({t for t, _ in _imports(m, p) if t != m}) for m, p in MODULES.items()}


def _layer(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_every_module_sits_in_a_layer():
    assert {_layer(m) for m in MODULES} <= set(LAYERS) | {"api"}


def test_imports_point_one_way_only():
    wrong = []
    for module, path in MODULES.items():
        for target, line in _imports(module, path):
            if RANK[_layer(target)] > RANK[_layer(module)]:
                wrong.append(f"{path.relative_to(REPO)}:{line}: {module} ({_layer(module) or 'api'}) "
                             f"imports {target} ({_layer(target) or 'api'}), a later layer")
    assert not wrong, "\n".join(wrong)


def test_no_import_cycles():
    state, stack, cycles = {}, [], []

    def visit(module):
        state[module] = "open"
        stack.append(module)
        for target in GRAPH[module]:
            if state.get(target) == "open":
                cycles.append(" -> ".join(stack[stack.index(target):] + [target]))
            elif target not in state:
                visit(target)
        stack.pop()
        state[module] = "done"

    for module in sorted(GRAPH):
        if module not in state:
            visit(module)
    assert not cycles, "\n".join(cycles)


def test_the_checker_sees_lazy_and_relative_imports(tmp_path):
    """The test above would pass vacuously if the parser missed imports inside functions."""
    lazy = [t for t, _ in _imports("planquad.experiments.assemble", MODULES["planquad.experiments.assemble"])]
    assert "planquad.controllers.finite_horizon" in lazy        # imported inside law_for
    assert "planquad.sim.native" in GRAPH["planquad.sim.continuous"]   # imported inside make_callback


@pytest.mark.parametrize("data", ["planquad/sim/planar_quad.xml",
                                  *sorted(str(p.relative_to(REPO)) for p in (REPO / "planquad/sim/native").glob("*.[ch]")),
                                  "planquad/logs/foxglove_schemas/foxglove.FrameTransform.fds",
                                  "planquad/logs/foxglove_schemas/foxglove.SceneUpdate.fds"])
def test_files_the_code_reads_are_package_data(data):
    import fnmatch
    import tomllib

    config = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    path = pathlib.PurePosixPath(data)
    shipped = any(fnmatch.fnmatch(str(path.relative_to(*package.split("."))), pattern)
                  for package, patterns in config.items() if path.is_relative_to(*package.split("."))
                  for pattern in patterns)
    assert shipped, f"{data} is not in [tool.setuptools.package-data]"
    assert (REPO / data).is_file()


def test_the_repository_model_is_the_package_model():
    assert (REPO / "models" / "planar_quad.xml").resolve() == (PACKAGE / "sim" / "planar_quad.xml").resolve()
