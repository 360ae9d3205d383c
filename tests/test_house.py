"""The shape of the house: one exception tree, honest ``__all__`` lists, imports that point one way."""

from __future__ import annotations

import ast
import importlib
import inspect
import pkgutil
from pathlib import Path

import gripflow

PACKAGE = Path(gripflow.__file__).parent


def _modules() -> list[str]:
    names = ["gripflow"]
    for info in pkgutil.walk_packages([str(PACKAGE)], prefix="gripflow."):
        names.append(info.name)
    return sorted(names)


def _source(name: str) -> Path:
    rel = name.split(".")[1:]
    path = PACKAGE.joinpath(*rel)
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


def _imports(name: str) -> list[tuple[str, list[str], int]]:
    """(module imported from, names, line) for every ``from gripflow... import ...`` in a module."""
    tree = ast.parse(_source(name).read_text())
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("gripflow") and node.level == 0:
            out.append((node.module, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("gripflow"):
                    out.append((a.name, [], node.lineno))
    return out


def test_every_exception_class_is_in_errors_and_under_the_root():
    from gripflow.errors import GripflowError

    outside, rootless = [], []
    for name in _modules():
        module = importlib.import_module(name)
        for attr, obj in vars(module).items():
            if inspect.isclass(obj) and issubclass(obj, BaseException) and obj.__module__ == name:
                if name != "gripflow.errors":
                    outside.append(f"{name}.{attr}")
                elif not issubclass(obj, GripflowError):
                    rootless.append(attr)
    assert not outside, f"exception classes outside gripflow/errors.py: {outside}"
    assert not rootless, f"exceptions not under GripflowError: {rootless}"


def test_all_names_what_exists_and_what_others_import():
    missing, left_out = [], []
    for name in _modules():
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", ()):
            if not hasattr(module, attr):
                missing.append(f"{name}.{attr}")
    for name in _modules():
        for source, names, line in _imports(name):
            target = importlib.import_module(source)
            public = getattr(target, "__all__", None)
            if public is None:
                continue
            for n in names:
                if n.startswith("_") or n == "*" or inspect.ismodule(getattr(target, n, None)):
                    continue
                if n not in public:
                    left_out.append(f"{name}:{line} imports {source}.{n}, which its __all__ leaves out")
    assert not missing, f"__all__ names what does not exist: {missing}"
    assert not left_out, "\n".join(left_out)
