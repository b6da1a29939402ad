"""The package's shape: no import circle (imports inside functions counted), old module paths
kept as deprecated or plain re-exports, the top-level vocabulary."""

import ast
import importlib
import sys
import warnings
from pathlib import Path

import pytest

import drake_topt

PACKAGE = Path(drake_topt.__file__).resolve().parent


def _module_name(file: Path) -> str:
    parts = list(file.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict:
    """module -> the package modules it imports by name (module level and inside functions)."""
    files = {_module_name(f): f for f in PACKAGE.rglob("*.py")}
    graph = {}
    for name, file in files.items():
        package = name if file.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(parts + ([base] if base else []))
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    deps.add(full if full in files else base)
            elif isinstance(node, ast.Import):
                deps.update(alias.name for alias in node.names)
        graph[name] = {d for d in deps if d in files and d != name}
    return graph


def cycles(graph: dict) -> list:
    """The strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_package_has_no_import_circle():
    graph = import_graph()
    assert len(graph) > 60 and "drake_topt.robot" in graph["drake_topt.problem_file"]
    assert cycles(graph) == []


def test_old_module_paths_still_import():
    from drake_topt import robot_data, robot_spec
    from drake_topt.robot import RobotSpec
    from drake_topt.robot._data import bundled_robot_data

    assert robot_spec.RobotSpec is RobotSpec
    assert robot_data.bundled_robot_data is bundled_robot_data
    from drake_topt._deprecation import DrakeToptDeprecationWarning

    sys.modules.pop("drake_topt.config", None)
    with pytest.warns(DrakeToptDeprecationWarning, match="drake_topt.problem_file"):
        config = importlib.import_module("drake_topt.config")
    from drake_topt.problem_file import PlanProblem, load_problem

    assert config.PlanProblem is PlanProblem and config.load_problem is load_problem


def test_the_top_level_vocabulary_is_what_users_get_back():
    for name in drake_topt.__all__:
        assert getattr(drake_topt, name) is not None, name
    for internal in ("FlexibleRobotSystems", "DeflectionCompensation"):
        assert internal not in drake_topt.__all__
    for record in ("Verification", "LimitCheck", "RepairRecord", "StreamCheck", "RobotSpec",
                   "PlanProblem", "PAPER_SMOOTH", "compare_with_toppra"):
        assert record in drake_topt.__all__
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert drake_topt.simulation.FlexibleRobotSystems  # still where diagram builders look
