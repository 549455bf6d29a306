"""The layout of the Python front end, read from the source with ``ast``
(nothing is imported):

- No import cycle between relnav's modules. What counts: the imports a
  module runs when it is imported, i.e. every ``import``/``from ... import``
  statement of its body outside functions and classes, including those
  under a top-level ``if`` or ``try``, except ``if TYPE_CHECKING:`` blocks
  (never run). An import inside a function runs later and is not counted.
  ``from relnav.x import y`` is an edge to ``relnav.x.y`` when that is a
  module, else to ``relnav.x``; a relative import is resolved against the
  importing module's package.
- argparse belongs to the command line: no module outside
  ``relnav/commands/`` and ``relnav/cli.py`` imports it, at any level.
- The library does not reach back into the command line: no module outside
  ``relnav/commands/``, ``relnav/cli.py`` and ``relnav/__main__.py`` imports
  ``relnav.cli`` or ``relnav.commands``, at any level.
- Every command module has ``register`` and ``run``, and every module of
  ``relnav/commands/`` is in ``COMMANDS``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "python" / "relnav"

COMMAND_LINE = {"relnav.cli", "relnav.__main__"}


def _modules() -> dict[str, Path]:
    """Module name -> source file, for every .py file of the package."""
    modules = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        modules[".".join(parts)] = path
    return modules


MODULES = _modules()


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _top_level(body: list[ast.stmt]) -> list[ast.stmt]:
    """The import statements run when a module body runs."""
    found: list[ast.stmt] = []
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            found.append(node)
        elif isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                found += _top_level(node.body)
            found += _top_level(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody):
                found += _top_level(block)
            for handler in node.handlers:
                found += _top_level(handler.body)
        elif isinstance(node, (ast.With, ast.For, ast.While)):
            found += _top_level(node.body)
    return found


def _targets(module: str, node: ast.stmt) -> list[str]:
    """The modules an import statement names (any, not only relnav's)."""
    if isinstance(node, ast.Import):
        return [alias.name for alias in node.names]
    assert isinstance(node, ast.ImportFrom)
    base = node.module or ""
    if node.level:
        package = module if MODULES[module].name == "__init__.py" else module.rsplit(".", 1)[0]
        for _ in range(node.level - 1):
            package = package.rsplit(".", 1)[0]
        base = f"{package}.{base}" if base else package
    names = []
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        names.append(sub if sub in MODULES else base)
    return names


def _imports(module: str, top_level_only: bool) -> set[str]:
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    nodes = (
        _top_level(tree.body)
        if top_level_only
        else [n for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
    )
    return {target for node in nodes for target in _targets(module, node)}


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` as a path (first module repeated at the end), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_package_is_found() -> None:
    assert "relnav.cli" in MODULES and "relnav.commands.run" in MODULES, MODULES


def test_no_import_cycle_between_relnav_modules() -> None:
    graph = {
        name: {target for target in _imports(name, True) if target in MODULES and target != name}
        for name in MODULES
    }
    assert _cycle(graph) is None, " -> ".join(_cycle(graph) or [])


def test_the_cycle_check_finds_a_cycle() -> None:
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None


def test_top_level_imports_skip_functions_and_type_checking() -> None:
    tree = ast.parse(
        "import a\n"
        "if TYPE_CHECKING:\n    import b\n"
        "try:\n    import c\nexcept ImportError:\n    import d\n"
        "def f():\n    import e\n"
    )
    found = {alias.name for node in _top_level(tree.body) for alias in node.names}
    assert found == {"a", "c", "d"}


def _outside_command_line(name: str) -> bool:
    return name not in COMMAND_LINE and not name.startswith("relnav.commands")


@pytest.mark.parametrize("name", sorted(filter(_outside_command_line, MODULES)))
def test_the_library_has_no_argparse_and_no_way_back_to_the_command_line(name: str) -> None:
    imported = _imports(name, False)
    assert "argparse" not in imported, f"{name} imports argparse: parsing belongs in commands/"
    back = sorted(
        target
        for target in imported
        if target in COMMAND_LINE or target.startswith("relnav.commands")
    )
    assert not back, f"{name} imports the command line: {back}"


def test_every_command_module_is_registered_and_has_register_and_run() -> None:
    tree = ast.parse(MODULES["relnav.commands"].read_text(encoding="utf-8"))
    listed = next(
        ast.literal_eval(node.value)
        for node in tree.body
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "COMMANDS"
    )
    present = {name.rsplit(".", 1)[1] for name in MODULES if name.startswith("relnav.commands.")}
    assert set(listed) == present
    for name in listed:
        tree = ast.parse(MODULES[f"relnav.commands.{name}"].read_text(encoding="utf-8"))
        functions = {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}
        assert {"register", "run"} <= functions, name
