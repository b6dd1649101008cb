"""No function in ``src/`` is longer than 60 lines, but the listed, commented ones.

Length: from the ``def`` line to the function's last line (docstring and comments
included, decorators not), by the AST; nested functions count on their own and inside
their parent. A function on the list that is no longer over the limit must leave the
list (so the list only shrinks).
"""

import ast
from pathlib import Path

import uvms_testing as ut

SRC = ut.REPO / 'src'
LIMIT = 60

# Compiled (numba) kernels kept in one piece: splitting them costs a call and array
# views per step in the hot loop, or (the unrolled RNEA, the Cholesky solve) would only
# cut a straight-line computation that is checked against the paper as a whole.
KERNELS = {
    'uvms_model/uvms_model/kernels.py::_cholesky_solve_inplace',  # unrolled 6+n solve
    'uvms_model/uvms_model/kernels.py::_rnea_into',  # the RNEA's two passes (Eq. 13 terms)
    'uvms_model/uvms_model/kernels.py::plant_steps_into',  # the plant's RK stages in place
    'uvms_model/uvms_model/kernels.py::_inertia_to_parent_add',  # unrolled 6x6 transform
    'uvms_model/uvms_model/kernels.py::end_effector_kinematics',  # J, Jdot in one pass
    'uvms_planner/uvms_planner/kernel.py::integrate',  # the band chain's integrator loop
    'uvms_allocator/uvms_allocator/kernels.py::control_period',  # one compiled call/period
    'uvms_allocator/uvms_allocator/kernels.py::_yoerger_inverse',  # lockstep bisection
}
# Python functions not split yet: none left (issue 25 split the last ones). A function
# added here must be one step of a pipeline that reads top to bottom, to be split.
NOT_YET: set[str] = set()
ALLOWED = KERNELS | NOT_YET


def long_functions(src: Path, limit: int = LIMIT) -> dict[str, int]:
    """Return ``{'<file>::<Class.func>': lines}`` of every function over ``limit`` lines."""
    found: dict[str, int] = {}

    def walk(node: ast.AST, where: str, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                length = (child.end_lineno or child.lineno) - child.lineno + 1
                if length > limit:
                    found[f'{where}::{prefix}{child.name}'] = length
                walk(child, where, f'{prefix}{child.name}.')
            elif isinstance(child, ast.ClassDef):
                walk(child, where, f'{prefix}{child.name}.')

    for path in sorted(src.glob('*/*/**/*.py')):
        walk(ast.parse(path.read_text(), filename=str(path)),
             path.relative_to(src).as_posix(), '')
    return found


def test_no_function_over_the_limit_but_the_listed():
    long = long_functions(SRC)
    new = {k: v for k, v in long.items() if k not in ALLOWED}
    assert not new, (f'functions over {LIMIT} lines (split them, or list a compiled kernel '
                     f'with the reason): {new}')


def test_the_list_only_holds_long_functions():
    stale = sorted(ALLOWED - set(long_functions(SRC)))
    assert not stale, f'no longer over {LIMIT} lines (or gone): take them off the list: {stale}'


def test_the_scan_sees_methods_and_nested_functions(tmp_path):
    package = tmp_path / 'dist' / 'pkg'
    package.mkdir(parents=True)
    body = '\n'.join(f'        x{i} = {i}' for i in range(60))
    (package / 'm.py').write_text(f'class A:\n    def f(self):\n{body}\n\n\ndef g():\n    pass\n')
    assert long_functions(tmp_path) == {'dist/pkg/m.py::A.f': 61}
