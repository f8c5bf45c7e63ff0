"""Declared fields: each family's parameters, checks and record come from its one declaration."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from symmo.constraints.base import Constraint
from symmo.errors import SpecError
from symmo.problem.families import load_families
from symmo.problem.fields import Field, merged
from symmo.terms.base import Term

ROOT = Path(__file__).resolve().parents[1]


def _families():
    load_families()
    return [
        cls
        for base in (Term, Constraint)
        for cls in base.families.values()
        if cls.__module__.startswith("symmo.")
    ]


@pytest.mark.parametrize("cls", _families(), ids=lambda c: c.family)
def test_parameter_fields_are_the_declared_parameters_and_nothing_else_declares_checks(cls):
    declared = merged(cls)
    assert all(isinstance(f, Field) for f in declared.values())
    assert cls.parameter_fields == tuple(n for n, f in declared.items() if f.parameter)
    # the checks live in the declaration: no family overrides the generic check of new values
    for klass in cls.__mro__:
        if klass.__module__.startswith(("symmo.terms", "symmo.constraints")):
            assert "check_parameter" not in klass.__dict__, klass


def _robot():
    from symmo.model.robot import load_robot

    return load_robot("apollo")


def _bad_both_ways(make, field: str, good, bad, match: str):
    """``bad`` is refused by the constructor and, as a new value, by with_parameter_items."""
    with pytest.raises(SpecError, match=match):
        make(bad)
    obj = make(good)
    with pytest.raises(SpecError, match=match):
        obj.with_parameter_items({field: np.asarray(bad, float)})
    again = obj.with_parameter_items({field: np.asarray(good, float)})
    assert np.allclose(np.asarray(getattr(again, field), float), np.asarray(getattr(obj, field), float))


def test_one_check_refuses_a_value_in_the_constructor_and_as_a_parameter():
    from symmo.constraints import AxisAlignment, JointGoal, VelocityLimits
    from symmo.constraints.goals import SurfaceContact
    from symmo.maps.geometry import Sphere
    from symmo.terms.derivatives import SquaredDerivative
    from symmo.terms.potentials import QuadraticPotential, UniformPotential

    robot = _robot()
    palm = robot.position("palm")
    _bad_both_ways(
        lambda c: QuadraticPotential(palm, [0.1, 0.2, 0.3], component_weights=c),
        "component_weights",
        [1.0, 2.0, 3.0],
        [1.0, -2.0, 3.0],
        ">= 0",
    )
    _bad_both_ways(
        lambda w: SquaredDerivative(palm, (1, 2), order_weights=w), "order_weights", [1, 2], [1, -1], ">= 0"
    )
    _bad_both_ways(lambda d: UniformPotential(palm, d), "direction", [0, 0, 2.0], [0, 0, 0], "nonzero")
    _bad_both_ways(lambda s: VelocityLimits(robot, scale=float(s[0])), "scale", [0.5], [0.0], "scale")
    _bad_both_ways(
        lambda w: QuadraticPotential(palm, [0, 0, 0], weight=float(w[0])), "weight", [2.0], [-1.0], "weight"
    )
    inside = np.asarray(robot.lower_limits) + 0.1
    outside = np.asarray(robot.upper_limits) + 0.5
    _bad_both_ways(lambda q: JointGoal(robot, q), "target", inside, outside, "outside its limits")
    aligned = AxisAlignment(robot, "palm", "z", [0, 0, 1.0])
    with pytest.raises(SpecError, match="helper"):
        aligned.with_parameter_items({"direction": np.eye(3)[aligned.helper]})
    contact = SurfaceContact(robot, ["palm"], Sphere([0.3, 0, 0.5], 0.05), offset=0.01)
    with pytest.raises(SpecError, match="finite"):
        contact.with_parameter_items({"offset": np.array(np.nan)})


def test_a_record_writes_what_the_declaration_says():
    from symmo.constraints.obstacles import ObstacleAvoidance
    from symmo.maps.geometry import Sphere

    robot = _robot()
    avoid = ObstacleAvoidance(robot, Sphere([0.4, 0.0, 0.6], 0.1), {"palm": 0.02}, label="ball")
    record = avoid.params()
    assert record["margins"] == {"palm": 0.02} and record["shape"]["kind"] == "sphere"
    with pytest.raises(SpecError, match="frame 'palm' must be >= 0"):
        avoid.with_parameter_items({"margins": np.array([-0.1])})


def test_the_how_to_example_defines_a_working_family():
    """The how-to's second example (docs/tutorials/new-family.md), run as written."""
    page = (ROOT / "docs" / "tutorials" / "new-family.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", page, flags=re.DOTALL)
    namespace = {"__name__": "how_to_new_family"}
    exec(compile(blocks[1], "new-family.md", "exec"), namespace)  # noqa: S102 - our own doc page
    cls = namespace["Stillness"]
    assert cls.parameter_fields == ("weight", "component_weights")
    robot = _robot()
    term = cls(robot.position("palm"), component_weights=[1.0, 2.0, 0.0], label="still")
    assert term.params() == {"component_weights": [1.0, 2.0, 0.0]}
    with pytest.raises(SpecError, match=">= 0"):
        term.with_parameter_items({"component_weights": np.array([1.0, -1.0, 0.0])})
    Term.families.pop("stillness", None)  # leave the registry as the other tests expect
