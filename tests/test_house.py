"""The shape of the house: one exception tree, honest ``__all__`` lists, imports that point one way."""

from __future__ import annotations

import ast
import importlib
import importlib.util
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


#: Which top-level parts of gripflow each part may import (README, "How the house is built").
#: Shared plumbing (errors, runtime, parallel) is below every stage; stages import downstream only.
ALLOWED = {
    "errors": set(),
    "runtime": {"errors"},
    "parallel": {"errors"},
    "datasets": {"errors"},
    "collectors": {"datasets", "errors", "parallel", "runtime"},
    "labelers": {"datasets", "errors", "parallel", "runtime"},
    "envs": {"collectors", "datasets", "errors", "labelers", "loaders", "models", "runtime"},
    "robots": {"collectors", "datasets", "errors", "labelers", "loaders", "models", "runtime"},
    "loaders": {"datasets", "errors"},
    "models": {"datasets", "errors", "loaders"},
    "viz": {"datasets", "errors", "loaders", "models"},
    "demo": {"collectors", "datasets", "errors", "labelers", "loaders", "models", "viz"},
    "cli_parser": {"datasets", "errors", "models"},
    "cli": {"cli_parser", "collectors", "datasets", "demo", "errors", "labelers", "models", "robots", "viz"},
    "__init__": {"errors"},
}


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_imports_point_one_way_and_never_into_another_parts_private_modules():
    wrong, private = [], []
    for name in _modules():
        here = _part(name)
        for source, names, line in _imports(name):
            there = _part(source)
            if there == here or source == "gripflow":  # the top-level package holds __version__ and the errors
                continue
            if there not in ALLOWED[here]:
                wrong.append(f"{name}:{line} imports {source} ({here} may import {sorted(ALLOWED[here])})")
            if any(p.startswith("_") for p in source.split(".")[1:]):
                private.append(f"{name}:{line} imports {source}, private to {there}")
    assert not wrong, "\n".join(wrong)
    assert not private, "\n".join(private)


def test_the_allowed_parts_are_the_packages_parts():
    parts = {_part(n) for n in _modules()}
    assert parts == set(ALLOWED), parts ^ set(ALLOWED)


def test_docstring_examples_run():
    import doctest

    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    ran = 0
    for name in _modules():
        module = importlib.import_module(name)
        for test in finder.find(module, name):
            if test.examples:
                ran += len(test.examples)
                runner.run(test)
    summary = runner.summarize(verbose=False)
    assert summary.failed == 0, f"{summary.failed} of {summary.attempted} docstring examples failed (printed above)"
    assert ran >= 5


# ---------------------------------------------------------------- tasks are plug-ins
#: The runners of each stage: they dispatch on the kind and must not name any task.
RUNNERS = ("gripflow.collectors.run", "gripflow.collectors.record", "gripflow.collectors", "gripflow.labelers.run",
           "gripflow.labelers.labeller", "gripflow.models.run", "gripflow.models.spec", "gripflow.viz.rerun_view",
           "gripflow.viz.stats", "gripflow.viz.layer", "gripflow.cli", "gripflow.cli_parser")


def _code_strings_and_imports(name: str):
    """String constants outside docstrings, and every imported module, of one module."""
    import ast

    path = importlib.util.find_spec(name).origin
    tree = ast.parse(Path(path).read_text())
    docstrings = {id(n.body[0].value) for n in ast.walk(tree)
                  if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and n.body
                  and isinstance(n.body[0], ast.Expr) and isinstance(n.body[0].value, ast.Constant)}
    strings = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
               and id(n) not in docstrings]
    imports = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    imports += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    return strings, imports


def test_no_stage_runner_names_a_task():
    """No runner names a labelled task (rope, ...). The calibration is the exception that proves it: it is
    every labeller's input, with its own command (`gripflow calibrate`) and its own file format."""
    from gripflow.datasets.tasks import TASKS

    kinds = {k for k, t in TASKS.items() if t.labels == "label"}
    assert kinds, "no labelled task registered"
    found = []
    for name in RUNNERS:
        strings, imports = _code_strings_and_imports(name)
        found += [f"{name}: the string {s!r}" for s in strings if s in kinds]
        found += [f"{name}: imports {m}" for m in imports for kind in kinds
                  if len(m.split(".")) > 2 and m.split(".")[2] == kind]
    assert not found, "\n".join(found)


def test_every_registered_task_has_its_folders():
    import dataclasses

    from gripflow.collectors import workcell_class
    from gripflow.collectors.workcell import Workcell
    from gripflow.datasets.card_specs import Card
    from gripflow.labelers.labeller import Labeller, labeller_for
    from gripflow.datasets.tasks import TASKS

    card_fields = {f.name for f in dataclasses.fields(Card)}
    for kind, t in TASKS.items():
        assert importlib.util.find_spec(f"gripflow.datasets.{kind}.card"), kind
        assert set(t.sections) <= card_fields, (kind, t.sections)
        assert issubclass(workcell_class(kind), Workcell) and workcell_class(kind).name == kind
        if t.labels == "label":
            assert isinstance(labeller_for(kind), Labeller) and labeller_for(kind).kind == kind
            assert importlib.util.find_spec(f"gripflow.datasets.{kind}.schema"), kind
            assert t.marker, f"{kind}: a labelled task names the feature that marks its datasets"
        elif t.labels:  # its episodes are used by another command (the calibration's)
            assert importlib.import_module(f"gripflow.labelers.{kind}").LABELLER is None


def test_each_task_folder_imports_only_its_own_task_and_those_it_builds_on():
    from gripflow.datasets.tasks import TASKS

    wrong = []
    for name in _modules():
        parts = name.split(".")
        if len(parts) < 3 or parts[2] not in TASKS:
            continue
        _, imports = _code_strings_and_imports(name)
        # every task may map through the calibration, and a task uses the tasks it declares it builds on
        for other in set(TASKS) - {parts[2], "calibration", *TASKS[parts[2]].builds_on}:
            wrong += [f"{name} imports {m}" for m in imports if len(m.split(".")) > 2 and m.split(".")[2] == other]
    assert not wrong, "\n".join(wrong)


def test_workcells_draw_through_the_shared_imaging_and_never_touch_the_codec():
    from gripflow.datasets.tasks import TASKS

    wrong = []
    for name in _modules():
        parts = name.split(".")
        if parts[1:2] != ["collectors"] or len(parts) < 3 or parts[2] not in TASKS:
            continue
        _, imports = _code_strings_and_imports(name)
        wrong += [f"{name} imports {m}" for m in imports
                  if m in ("gripflow.collectors.jpeg", "gripflow.collectors.tile_kernels") or m == "pybullet"]
    assert not wrong, "\n".join(wrong)


def test_the_makefiles_python_snippets_name_what_exists():
    """`make venv` runs these on a fresh machine; a moved module must not break set-up there."""
    import re

    makefile = (PACKAGE.parent / "Makefile").read_text()
    snippets = re.findall(r'python -c "([^"]+)"', makefile)
    assert snippets
    for code in snippets:
        for module, names in re.findall(r"from ([\w.]+) import ([\w, ]+)", code):
            mod = importlib.import_module(module)
            for n in names.split(","):
                assert hasattr(mod, n.strip()), f"Makefile: {module}.{n.strip()} does not exist"
