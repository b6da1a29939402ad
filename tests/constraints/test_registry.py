"""The one registry of the keyword families (``drake_topt.constraints.keywords``): every place
that lists the limit keywords agrees with it, and a family added with one registry entry is built
from its keyword."""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import numpy as np
import pytest

from drake_topt import PlanOptions, planner, plan, verification
from drake_topt import problem_file as config
from drake_topt.constraints import (AccelerationLimits, CartesianSpeedLimit, ConstraintFamily,
                                    JerkPenalty, MotorTorqueLimits, TorqueLimits,
                                    TorqueRateLimits, VelocityLimits, band_check, keywords)
from drake_topt.constraints.keywords import (KEYWORD_FAMILIES, LIMIT_KEYWORDS, KeywordFamily,
                                             families_from_keywords)

README = Path(__file__).resolve().parents[2] / "README.md"
#: Figures of the whole plan, not of one family (``stages.verify_attempt``: jerk_figures).
PLAN_FIGURES = {"peak_jerk", "total_jerk"}


def _same(a, b) -> bool:
    return type(a) is type(b) and a == b


def test_the_derived_tables_are_the_registry():
    assert LIMIT_KEYWORDS == {k: v for e in KEYWORD_FAMILIES for k, v in e.keywords.items()}
    assert planner._FAMILY_KEYWORDS == {e.name: tuple(e.keywords) for e in KEYWORD_FAMILIES}
    assert config._LIMIT_FIELDS == tuple(LIMIT_KEYWORDS)
    assert len({e.name for e in KEYWORD_FAMILIES}) == len(KEYWORD_FAMILIES)
    assert sum(len(e.keywords) for e in KEYWORD_FAMILIES) == len(LIMIT_KEYWORDS)


def test_plan_signature_and_docstring_list_every_keyword():
    params = inspect.signature(plan).parameters
    for name, default in LIMIT_KEYWORDS.items():
        assert name in params, f"plan() has no keyword {name!r}"
        assert params[name].kind is inspect.Parameter.KEYWORD_ONLY, name
        assert _same(params[name].default, default), (name, params[name].default, default)
        assert re.search(rf"\b{name}\b", plan.__doc__), f"plan()'s docstring omits {name!r}"
    # Nothing else in the signature is a limit keyword: the rest are options, the boundary and
    # the duration.
    other = {"robot", "path", "s_dot_start", "s_dot_end", "duration", "options", "constraints",
             "torque_midpoints"} | {f.name for f in dataclasses.fields(PlanOptions)}
    assert set(params) - other == set(LIMIT_KEYWORDS)


def test_plan_problem_fields_and_example_set_every_keyword():
    fields = {f.name: f for f in dataclasses.fields(config.PlanProblem)}
    for name, default in LIMIT_KEYWORDS.items():
        assert name in fields, f"PlanProblem has no field {name!r}"
        assert _same(fields[name].default, default), (name, fields[name].default, default)
        assert re.search(rf"^{name}:", config.EXAMPLE, re.M), f"config.EXAMPLE omits {name!r}"
    # The list-valued limits of a problem file reach plan() as float arrays.
    problem = config.PlanProblem(**{name: [1.0, 2.0] for e in KEYWORD_FAMILIES
                                    for name in e.array_keywords})
    kw = problem.plan_keywords()
    assert set(LIMIT_KEYWORDS) <= set(kw)
    for e in KEYWORD_FAMILIES:
        for name in e.array_keywords:
            assert isinstance(kw[name], np.ndarray) and kw[name].dtype == float, name


def test_verification_fields_are_the_registry_figures():
    assert verification._RATIO_FIELDS == {e.name: e.ratio_field for e in KEYWORD_FAMILIES
                                          if e.ratio_field is not None}
    named = {e.ratio_field for e in KEYWORD_FAMILIES if e.ratio_field} | {
        f for e in KEYWORD_FAMILIES for f in e.figure_fields}
    assert set(verification.FIGURE_FIELDS) == named | PLAN_FIGURES
    fields = {f.name for f in dataclasses.fields(verification.Verification)}
    assert set(verification.FIGURE_FIELDS) <= fields


def _readme_table() -> dict:
    """README.md's keyword table: family class -> its keywords, in the table's order."""
    text = README.read_text()
    head = text.index("| keyword | family | limit |")
    rows = {}
    for line in text[head:].splitlines()[2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows[cells[1].strip("`")] = tuple(re.findall(r"`([^`]+)`", cells[0]))
    return rows


def test_readme_and_package_docs_table_every_family_and_keyword():
    assert _readme_table() == {e.family: tuple(e.keywords) for e in KEYWORD_FAMILIES}
    import drake_topt.constraints as constraints

    for e in KEYWORD_FAMILIES:
        assert f":class:`{e.family}`" in constraints.__doc__, e.family
        assert getattr(constraints, e.family).name == e.name


def test_the_builtin_families_say_what_the_planner_asks(m16ib):
    assert ConstraintFamily.ramp is None and not ConstraintFamily.builtin_per_joint
    assert not (ConstraintFamily.needs_c2_path or ConstraintFamily.adds_jerk_cost
                or ConstraintFamily.toppra_torque)
    assert ConstraintFamily.jerk_normalization is None
    for cls in (TorqueLimits, MotorTorqueLimits, VelocityLimits, CartesianSpeedLimit,
                AccelerationLimits, JerkPenalty, TorqueRateLimits):
        assert cls.builtin_per_joint, cls
    assert [c for c in (TorqueLimits, MotorTorqueLimits, TorqueRateLimits, VelocityLimits)
            if c.toppra_torque] == [TorqueLimits]
    assert TorqueRateLimits.needs_c2_path and not TorqueLimits.needs_c2_path
    qdd = np.full(6, 30.0)
    fams = {f.name: f for f in families_from_keywords(m16ib, acceleration_limits=qdd,
                                                      acceleration_ramp=(0.02, 0.98),
                                                      jerk_weight=0.02)}
    assert fams["acceleration"].ramp is not None and fams["torque"].ramp is None
    assert fams["jerk"].adds_jerk_cost and not fams["acceleration"].adds_jerk_cost
    np.testing.assert_array_equal(fams["jerk"].jerk_normalization, qdd)
    np.testing.assert_array_equal(fams["acceleration"].jerk_normalization, qdd)


class TinySpeedLimit(ConstraintFamily):
    """|q'_i| <= v on every joint, rad/s: a family for one registry entry."""

    name = "tiny_speed"

    def __init__(self, robot, v):
        self.joint_names, self.v = robot.joint_names, float(v)

    def add_to(self, tp, data):
        raise NotImplementedError  # only built here

    def measure(self, motion):
        return band_check(self.name, motion.v, -self.v, self.v, motion.s, motion.t,
                          self.joint_names)


def test_a_family_added_with_one_registry_entry_is_built_from_its_keyword(m16ib, monkeypatch):
    entry = KeywordFamily(
        "tiny_speed", "TinySpeedLimit", {"tiny_speed_limit": None},
        lambda robot, values, built: ([] if values["tiny_speed_limit"] is None
                                      else [TinySpeedLimit(robot, values["tiny_speed_limit"])]))
    before = [f.name for f in families_from_keywords(m16ib)]
    with pytest.raises(TypeError, match="tiny_speed_limit"):
        families_from_keywords(m16ib, tiny_speed_limit=1.5)
    monkeypatch.setattr(keywords, "KEYWORD_FAMILIES", [*KEYWORD_FAMILIES, entry])
    assert keywords.limit_keywords()["tiny_speed_limit"] is None
    assert keywords.family_keywords()["tiny_speed"] == ("tiny_speed_limit",)
    assert [f.name for f in families_from_keywords(m16ib)] == before
    families = families_from_keywords(m16ib, tiny_speed_limit=1.5,
                                      torque_rate_limits=np.full(6, 1e3))
    assert [f.name for f in families] == [*before, "torque_rate", "tiny_speed"]
    assert isinstance(families[-1], TinySpeedLimit) and families[-1].v == 1.5
