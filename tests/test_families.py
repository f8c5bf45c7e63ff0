"""The term and constraint registry: every family registered once, rebuildable, documented."""

from pathlib import Path

import pytest

from symmo.constraints.base import Constraint
from symmo.problem.families import load_families, schema_text
from symmo.terms.base import Term

ROOT = Path(__file__).resolve().parents[1]


def _subclasses(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _subclasses(sub)


@pytest.mark.parametrize("base", [Term, Constraint])
def test_every_subclass_is_a_registered_family_or_a_base_of_families(base):
    load_families()
    registered = set(base.families.values())
    assert len(registered) == len(base.families) >= 9
    for cls in _subclasses(base):
        if not cls.__module__.startswith("symmo."):
            continue  # the tests' own classes
        if "family" in cls.__dict__:
            assert base.families[cls.family] is cls, cls
        else:  # an intermediate base: it must not pass for one of its families
            assert cls.family == base.family, f"{cls.__qualname__} inherits the family {cls.family!r}"


def test_a_taken_family_name_is_refused():
    with pytest.raises(TypeError, match="'squared_derivative' is symmo.terms.derivatives.SquaredDerivative"):

        class Twin(Term):
            family = "squared_derivative"

    assert Term.families["squared_derivative"].__name__ == "SquaredDerivative"


def test_the_default_reader_takes_each_argument_by_name_and_refuses_a_missing_one():
    from symmo.errors import SpecError
    from symmo.io.spec import constraint_from_spec
    from symmo.model.robot import load_robot

    robot = load_robot("apollo")
    from symmo.constraints import VelocityLimits

    limits = VelocityLimits(robot, scale=0.7, times="free", label="slow")
    again = constraint_from_spec(limits.to_spec(), robot)
    assert type(again) is VelocityLimits and again.to_spec() == limits.to_spec()
    broken = {k: v for k, v in limits.to_spec().items() if k != "scale"}
    again = constraint_from_spec(broken, robot)  # scale has a default: the record may leave it out
    assert again.scale == 1.0
    with pytest.raises((KeyError, SpecError)):
        constraint_from_spec({"constraint": "joint_goal", "label": "g", "times": "end"}, robot)


def test_the_schema_page_lists_every_family_as_generated():
    page = (ROOT / "docs" / "spec-schema.md").read_text()
    assert schema_text(page) == page, "docs/spec-schema.md is stale: run python docs/generate_schema.py"
    for base in (Term, Constraint):
        for family, cls in base.families.items():
            assert (f"| `{family}` |" in page) == cls.__module__.startswith("symmo."), family
