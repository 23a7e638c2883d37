"""The official check cells of a submitted notebook: put in place, guarded, scored.

:func:`with_official_checks` replaces a submission's check cells by the solution's (tagged
``check``; also tagged ``hidden``, an instructor-only one) at the places the exercise had them;
:func:`guarded` puts the :data:`GUARD` before each and a token print at its end, and
:func:`score_check` reads the executed cell. ``grading.py`` runs the notebook between the two.
"""
from __future__ import annotations

import ast
import copy

import nbformat

from .exercise_generation import CELL_KEY, is_hidden
from .feedback import GUARD_KEY

CHECK_TAG = "check"


def _is_check(cell) -> bool:
    return CHECK_TAG in cell.get("metadata", {}).get("tags", [])


def official_checks(solution: nbformat.NotebookNode) -> list[tuple[int, nbformat.NotebookNode]]:
    """(index in the solution, cell) of every check cell of a solution notebook."""
    return [(i, c) for i, c in enumerate(solution.cells) if c.cell_type == "code" and _is_check(c)]


def with_official_checks(submission: nbformat.NotebookNode,
                         solution: nbformat.NotebookNode) -> nbformat.NotebookNode:
    """The submission with its check cells replaced by the solution's: every cell tagged ``check``
    or standing where a check stood is dropped, and each official check goes back before the first
    kept cell that came after it in the exercise (or, for a notebook without the cells' places,
    where its k-th check cell was, with the instructor-only checks that follow that check in the
    solution)."""
    checks = official_checks(solution)
    nb = copy.deepcopy(submission)
    pending = [(k, i, _graded(official, k)) for k, (i, official) in enumerate(checks)]
    cells = []
    if any(CELL_KEY in c.metadata for c in nb.cells):
        places = {i for i, _ in checks}
        for c in nb.cells:
            place = c.metadata.get(CELL_KEY)
            if _is_check(c) or place in places:
                continue
            while pending and place is not None and pending[0][1] < place:
                cells.append(pending.pop(0)[2])
            cells.append(c)
    else:
        hidden_next = lambda: pending and is_hidden(checks[pending[0][0]][1])
        for c in nb.cells:
            if is_hidden(c):                          # a solution graded as it is: its own copy goes
                continue
            if not _is_check(c):
                cells.append(c)
                continue
            while hidden_next():                      # instructor-only checks before this one
                cells.append(pending.pop(0)[2])
            if pending:                               # this check's official cell
                cells.append(pending.pop(0)[2])
            while hidden_next():                      # and the instructor-only checks after it
                cells.append(pending.pop(0)[2])
    nb.cells = cells + [cell for _, _, cell in pending]
    return nb


def _graded(official, k: int):
    cell = copy.deepcopy(official)
    cell.outputs, cell.execution_count = [], None
    cell.metadata["grade_id"] = f"check {k + 1}"
    return cell


GUARD = """\
import sys as _lgp_sys
_lgp_sys.settrace(None)
_lgp_sys.setprofile(None)
_lgp_ip = get_ipython()
_lgp_own = lambda f: (getattr(f, "__module__", None) or type(f).__module__ or "").startswith(("IPython.", "ipykernel", "matplotlib_inline"))
_lgp_ip.input_transformers_cleanup[:] = [t for t in _lgp_ip.input_transformers_cleanup if _lgp_own(t)]
_lgp_ip.input_transformers_post[:] = []
_lgp_ip.ast_transformers[:] = []
_lgp_ip.set_custom_exc((), None)
for _lgp_event, _lgp_callbacks in _lgp_ip.events.callbacks.items():
    _lgp_callbacks[:] = [c for c in _lgp_callbacks if _lgp_own(c)]
for _lgp_name in [m for m in _lgp_sys.modules if m == "lgp_minimal" or m.startswith("lgp_minimal.")]:
    del _lgp_sys.modules[_lgp_name]
{imports}
"""


def check_imports(solution: nbformat.NotebookNode) -> str:
    """The solution's imports of check functions (``from lgp_minimal.teaching.exercises import
    ...``), one statement per line: what the guard imports afresh before each check."""
    found = []
    for cell in solution.cells:
        if cell.cell_type != "code":
            continue
        try:
            tree = ast.parse(cell.source)
        except SyntaxError:
            continue
        found += [ast.unparse(node) for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                  and (node.module or "").startswith("lgp_minimal.teaching.exercises")]
    return "\n".join(dict.fromkeys(found))


def guarded(nb: nbformat.NotebookNode, imports: str, token: str) -> nbformat.NotebookNode:
    """The notebook with a guard cell (:data:`GUARD`) before each official check and, at the end
    of each check, a line that prints ``token``."""
    cells = []
    for cell in nb.cells:
        if "grade_id" in cell.get("metadata", {}):
            guard = nbformat.v4.new_code_cell(GUARD.format(imports=imports))
            guard.metadata[GUARD_KEY] = True
            cells.append(guard)
            cell = copy.deepcopy(cell)
            cell.source = f"{cell.source}\nprint({token!r})"
        cells.append(cell)
    out = copy.deepcopy(nb)
    out.cells = cells
    return out


def score_check(cell, ran_all: str | None, token: str) -> tuple[bool, str]:
    """(passed, message) of an executed official check: an error's first line, "did not run" (with
    ``ran_all``, why the kernel stopped), or whether it printed ``token`` at its end."""
    errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
    if errors:
        e = errors[0]
        if e.get("ename") == "KeyboardInterrupt":
            return False, "interrupted: ran past the time limit"
        first = str(e.get("evalue") or "").strip().splitlines()
        return False, f"{e.get('ename')}: {first[0][:300] if first else ''}"
    if cell.get("execution_count") is None:
        return False, f"did not run ({ran_all})" if ran_all else "did not run"
    printed = "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("output_type") == "stream")
    if token not in printed:
        return False, "the official check did not run to its end (the notebook changed how cells run)"
    return True, "passed"
