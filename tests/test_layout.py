"""The shape of the code: modules keep to their own names, one function name means one function in the
add-on, modules stay readable in one sitting, and what the code cites is in the repository."""
from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

import pytest

from blender_env import REPO_ROOT

SOURCE_ROOTS = ("contact_forecast_addon", "model", "tests")
MAX_LINES = 400
API_MAX_LINES = 300
OWN_TOP_LEVEL = {"model", "contact_forecast_addon", "addon_source", "batch_runs", "blender_env", "blender_scenes",
                 "build_extension", "contact_visuals", "forecast_rigs", "solve_rigs"}


def python_files(*roots: str) -> list[Path]:
    return sorted(p for root in roots for p in (REPO_ROOT / root).rglob("*.py") if "__pycache__" not in p.parts)


def relative(path: Path) -> str:
    return path.relative_to(REPO_ROOT).as_posix()


def is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def own_import(node: ast.ImportFrom | ast.Import) -> bool:
    if isinstance(node, ast.ImportFrom):
        return node.level > 0 or (node.module or "").split(".")[0] in OWN_TOP_LEVEL
    return any(alias.name.split(".")[0] in OWN_TOP_LEVEL for alias in node.names)


def private_uses(tree: ast.AST) -> list[str]:
    """`from x import _y` and `module._y` where x / module is one of the project's own modules."""
    found, modules = [], set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)) and own_import(node):
            for alias in node.names:
                if isinstance(node, ast.ImportFrom) and is_private(alias.name):
                    found.append(f"line {node.lineno}: from {'.' * node.level}{node.module or ''} import {alias.name}")
                modules.add(alias.asname or alias.name.split(".")[0])
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in modules
                and is_private(node.attr)):
            found.append(f"line {node.lineno}: {node.value.id}.{node.attr}")
    return found


def test_no_module_uses_another_modules_private_names():
    offenders = {}
    for path in python_files(*SOURCE_ROOTS):
        uses = private_uses(ast.parse(path.read_text(), str(path)))
        if uses:
            offenders[relative(path)] = uses
    assert offenders == {}


def test_the_private_name_check_catches_both_forms():
    tree = ast.parse("from .story import _try_activity\nfrom . import api\nimport numpy as np\n"
                     "api._armature(1)\nnp._NoValue\n")
    assert private_uses(tree) == ["line 1: from .story import _try_activity", "line 4: api._armature"]


def top_level_functions(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(), str(path))
    return [n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))]


def test_no_function_name_is_defined_in_two_addon_modules():
    where: dict[str, list[str]] = {}
    for path in python_files("contact_forecast_addon"):
        for name in top_level_functions(path):
            where.setdefault(name, []).append(relative(path))
    assert {name: paths for name, paths in where.items() if len(paths) > 1} == {}


@pytest.mark.parametrize("root", ["contact_forecast_addon", "model"])
def test_modules_stay_under_the_line_budget(root):
    long = {relative(p): n for p in python_files(root) if (n := len(p.read_text().splitlines())) > MAX_LINES}
    assert long == {}


def test_the_api_is_a_facade():
    assert len((REPO_ROOT / "contact_forecast_addon" / "api.py").read_text().splitlines()) <= API_MAX_LINES


CITED = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)*[\w.-]+\.md)\b")


def prose(path: Path) -> str:
    """The docstrings and comments of a module: where the code cites documents."""
    text = path.read_text()
    tree = ast.parse(text, str(path))
    parts = [ast.get_docstring(n) or "" for n in ast.walk(tree)
             if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef))]
    parts += [t.string for t in tokenize.generate_tokens(io.StringIO(text).readline) if t.type == tokenize.COMMENT]
    return "\n".join(parts)


def test_the_code_cites_only_documents_in_the_repository():
    missing = {}
    for path in python_files(*SOURCE_ROOTS):
        for name in CITED.findall(prose(path)):
            if not any((base / name).exists() for base in (REPO_ROOT, path.parent, REPO_ROOT / "docs")):
                missing.setdefault(relative(path), []).append(name)
    assert missing == {}
