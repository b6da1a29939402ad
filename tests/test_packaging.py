"""The package metadata ships every subpackage and declares what the code imports."""

import ast
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
tomllib = pytest.importorskip("tomllib")


def _pyproject():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_subpackage_is_listed_for_the_wheel():
    # An editable install finds any directory; a wheel ships only the listed packages.
    listed = set(_pyproject()["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "drake_topt").rglob("__init__.py")}
    assert found - listed == set(), "packages missing from pyproject.toml"


def test_every_third_party_import_is_a_declared_dependency():
    project = _pyproject()["project"]
    declared = {d.split(">")[0].split("[")[0].split("=")[0].strip().lower()
                for group in [project["dependencies"],
                              *project["optional-dependencies"].values()] for d in group}
    names = {"pydrake": "drake", "yaml": "pyyaml", "distributed": "dask"}
    imported = set()
    for path in (ROOT / "drake_topt").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                imported.add(node.module.split(".")[0])
    third_party = {m for m in imported
                   if m not in sys.stdlib_module_names and m != "drake_topt"}
    missing = {m for m in third_party if names.get(m, m).lower() not in declared}
    assert missing == set()


def test_plan_verification_warning_is_exported():
    import drake_topt
    from drake_topt.verification import PlanVerificationWarning

    assert drake_topt.PlanVerificationWarning is PlanVerificationWarning
    assert "PlanVerificationWarning" in drake_topt.__all__
