"""The package tree is the architecture (docs/architecture.md): each layer imports only from
the layers below it, and the layers that claim to need no JAX import none."""

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).parent.parent / "lsevo"
# docs/architecture.md's table, bottom up: a module may import its own layer or a lower one.
RANK = {
    "runtime": 0,
    "robots": 0,
    "sim": 1,
    "learners": 1,
    "store": 2,
    "engine": 3,
    "experiment": 4,
    "analysis": 5,
    "evolution": 6,
    "rl": 6,
    "interop": 6,
    "cli": 7,
    "__init__": 7,
}


def _layer(module: str) -> str:
    """The layer of a dotted lsevo module name ("lsevo.sim.trial" -> "sim")."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every lsevo import in a file, those inside functions included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("lsevo"):
            names = [node.module] if node.module != "lsevo" else []
            names += [f"lsevo.{a.name}" for a in node.names if node.module == "lsevo"]
            found += [(node.lineno, name) for name in names]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("lsevo")]
    return found


def _modules() -> list[tuple[str, Path]]:
    return [
        (".".join(("lsevo", *p.relative_to(PACKAGE).with_suffix("").parts)), p)
        for p in sorted(PACKAGE.rglob("*.py"))
    ]


def test_every_module_belongs_to_a_known_layer():
    assert {_layer(name) for name, _ in _modules()} == set(RANK)


def test_layers_import_only_from_below():
    upward = [
        f"{path.relative_to(PACKAGE.parent)}:{line} imports {target}"
        for name, path in _modules()
        for line, target in _imports(path)
        if RANK[_layer(target)] > RANK[_layer(name)]
        or (RANK[_layer(target)] == RANK[_layer(name)] and _layer(target) != _layer(name))
    ]
    assert not upward, "\n".join(upward)


def test_the_rank_check_sees_an_upward_import(tmp_path):
    """The check above can fail: a robots module importing the experiment layer is caught."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from lsevo.experiment import runner\n")
    ((line, target),) = _imports(bad)
    assert line == 2 and RANK[_layer(target)] > RANK[_layer("lsevo.robots.bad")]


@pytest.mark.parametrize(
    ("modules", "absent"),
    [
        (["lsevo.robots.body", "lsevo.robots.suite", "lsevo.robots.traits"], ["jax", "mujoco"]),
        (["lsevo.sim.union", "lsevo.sim.config", "lsevo.store.results"], ["jax"]),
        (["lsevo.interop.revolve2"], ["jax", "mujoco"]),  # imports in revolve2's numpy < 2
    ],
)
def test_layers_that_need_no_jax_import_none(modules, absent):
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in modules)
        + f"print(sorted(m for m in {absent!r} if m in sys.modules))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]", done.stdout


def _strings(path: Path) -> list[tuple[int, str]]:
    """(line, value) of every string constant of a file's code, docstrings left out."""
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and id(node) not in docstrings
    ]


def test_the_default_neighbour_rule_has_one_home():
    """ "within2" is written once, as lsevo.sim.config.DEFAULT_RULE and its Literal, and read by
    the CPG's network; every other default names DEFAULT_RULE."""
    spelt = {
        str(path.relative_to(PACKAGE.parent))
        for _, path in _modules()
        for _, value in _strings(path)
        if value == "within2"
    }
    assert spelt == {"lsevo/sim/config.py", "lsevo/sim/cpg.py"}


def test_one_module_tells_the_simulators_apart_by_name():
    """Only lsevo.sim.config compares an impl to a simulator's name (`runs_c`, `runs_warp`);
    the others ask it."""
    comparing = {
        str(path.relative_to(PACKAGE.parent))
        for _, path in _modules()
        if re.search(r"impl ==", path.read_text())
    }
    assert comparing == {"lsevo/sim/config.py"}


def test_the_tests_mirror_the_package():
    """tests/ has one folder per subpackage of lsevo/ (and experiments/ for its scripts)."""
    tests = Path(__file__).parent
    folders = {p.name for p in tests.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    subpackages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert folders == subpackages | {"experiments"}
