"""Test-side helper: every absolute import statement of a package's sources (lazy ones too)."""
from __future__ import annotations

import ast
from pathlib import Path


def absolute_imports(pkg_dir: Path, skip_parts=("build",)):
    """Yield (path, module) for every ``import m`` / ``from m import ...`` (level 0) under pkg_dir,
    leaving out files under a directory named in ``skip_parts``."""
    for path in sorted(pkg_dir.rglob("*.py")):
        if set(path.relative_to(pkg_dir).parts) & set(skip_parts):
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                for alias in node.names:
                    yield path, alias.name
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                yield path, node.module
