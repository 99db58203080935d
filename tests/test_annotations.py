"""Every public function and method of the application (``khepera/app``)
annotates each parameter and its return, so that mypy checks its callers.

The core (``khepera/`` minus ``app/``) and ``psl/`` need no test of their own:
mypy's strict mode (pyproject.toml) refuses any unannotated function there.
Public here means: a module-level function or a method of a module-level class
whose name does not start with ``_`` (dunder methods count; ``__init__`` needs
no return annotation). Functions nested in functions are not API.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
APP = ROOT / "khepera" / "app"


def _public(name: str) -> bool:
    return not name.startswith("_") or (name.startswith("__") and name.endswith("__"))


def unannotated(source: str, where: str) -> list[str]:
    """``where:line name (what is missing)`` for each public function of
    ``source`` that lacks a parameter or return annotation."""
    found = []

    def check(function: ast.FunctionDef | ast.AsyncFunctionDef, name: str, method: bool) -> None:
        a = function.args
        params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
        params += [p for p in (a.vararg, a.kwarg) if p is not None]
        static = any(
            isinstance(d, ast.Name) and d.id == "staticmethod" for d in function.decorator_list
        )
        if method and not static:
            params = params[1:]  # self or cls: the checker knows their type
        missing = [p.arg for p in params if p.annotation is None]
        if function.returns is None and function.name != "__init__":
            missing.append("return")
        if missing:
            found.append(f"{where}:{function.lineno} {name} ({', '.join(missing)})")

    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(node.name):
            check(node, node.name, method=False)
        elif isinstance(node, ast.ClassDef) and _public(node.name):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(item.name):
                    check(item, f"{node.name}.{item.name}", method=True)
    return found


def test_every_public_function_of_the_application_is_annotated():
    missing = []
    for path in sorted(APP.rglob("*.py")):
        relative = path.relative_to(ROOT).as_posix()
        missing += unannotated(path.read_text(encoding="utf-8"), relative)
    assert missing == []


def test_the_check_finds_a_missing_parameter_return_and_method_annotation():
    source = (
        "def public(a, b: int) -> int: ...\n"
        "def no_return(a: int): ...\n"
        "def _private(a): ...\n"
        "class Thing:\n"
        "    def __init__(self, x): ...\n"
        "    def method(self, y: int) -> None:\n"
        "        def nested(z): ...\n"
        "    @classmethod\n"
        "    def make(cls, z) -> 'Thing': ...\n"
        "    @staticmethod\n"
        "    def helper(w: int): ...\n"
        "class _Hidden:\n"
        "    def method(self, v): ...\n"
    )
    assert unannotated(source, "m.py") == [
        "m.py:1 public (a)",
        "m.py:2 no_return (return)",
        "m.py:5 Thing.__init__ (x)",
        "m.py:9 Thing.make (z)",
        "m.py:11 Thing.helper (return)",
    ]
