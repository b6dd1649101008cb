"""No import cycle anywhere in ``src/``: the module graph is a DAG.

The graph is read statically (AST, every ``import`` and ``from ... import`` anywhere in a
file, function-level imports included, since a deferred import that closes a circle still
is one): module -> the workspace modules it names. ``from pkg import name`` is an edge to
``pkg.name`` where that is a module, otherwise to ``pkg`` (its ``__init__``); the implicit
import of a module's own parent packages is not an edge (every submodule would otherwise
close a circle with its package). A circle is reported as ``a -> b -> ... -> a``.
"""

import ast
from pathlib import Path

import uvms_testing as ut

SRC = ut.REPO / 'src'


def module_files(src: Path) -> dict[str, Path]:
    """Map each module's dotted name to its file, for every ``src/<dist>/<pkg>/**.py``."""
    found: dict[str, Path] = {}
    for path in sorted(src.glob('*/*/**/*.py')):
        dist, *parts = path.relative_to(src).with_suffix('').parts
        if not parts or not (src / dist / parts[0] / '__init__.py').exists():
            continue  # setup.py and anything outside a package
        if parts[-1] == '__init__':
            parts = parts[:-1]
        found['.'.join(parts)] = path
    return found


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Return module -> the workspace modules it imports (see the module docstring)."""
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == '__init__.py' else name.rpartition('.')[0]
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            if isinstance(node, ast.Import):
                edges.update(alias.name for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split('.')[: len(package.split('.')) - node.level + 1]
                    origin = '.'.join(base + ([node.module] if node.module else []))
                else:
                    origin = node.module or ''
                for alias in node.names:
                    sub = f'{origin}.{alias.name}'
                    edges.add(sub if sub in modules else origin)
        graph[name] = {edge for edge in edges if edge in modules and edge != name}
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Return one circle ``[a, b, ..., a]`` of the graph, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: finished
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for start in sorted(graph):
        if start not in state:
            found = visit(start)
            if found:
                return found
    return None


def test_src_has_no_import_cycle():
    modules = module_files(SRC)
    assert len(modules) > 50, f'only {len(modules)} modules found under {SRC}'
    cycle = find_cycle(import_graph(modules))
    assert cycle is None, 'import cycle: ' + ' -> '.join(cycle or [])


def test_a_planted_cycle_is_found(tmp_path):
    """The scan sees a function-level import that closes a circle over three modules."""
    package = tmp_path / 'dist_a' / 'pkg_a'
    package.mkdir(parents=True)
    (package / '__init__.py').write_text('')
    (package / 'one.py').write_text('from pkg_a import two\n')
    (package / 'two.py').write_text('from .three import f\n')
    (package / 'three.py').write_text('def f():\n    from pkg_a.one import g\n    return g\n')
    (package / 'four.py').write_text('import pkg_a.one\n')
    cycle = find_cycle(import_graph(module_files(tmp_path)))
    assert cycle == ['pkg_a.one', 'pkg_a.two', 'pkg_a.three', 'pkg_a.one']
    (package / 'three.py').write_text('def f():\n    return 1\n')
    assert find_cycle(import_graph(module_files(tmp_path))) is None
