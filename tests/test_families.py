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
            continue  # the tests' and users' own classes need no reader
        own = "family" in cls.__dict__
        if own:
            assert base.families[cls.family] is cls, cls
            assert "from_spec" in cls.__dict__, cls
        else:  # an intermediate base: it must not pass for one of its families
            assert cls.family == base.family, f"{cls.__qualname__} inherits the family {cls.family!r}"


def test_a_class_without_a_reader_is_not_registered_and_a_taken_name_is_refused():
    class NoReader(Term):
        family = "test_no_reader"

    with pytest.raises(TypeError, match="'squared_derivative' is symmo.terms.derivatives.SquaredDerivative"):

        class Twin(Term):
            family = "squared_derivative"

            @classmethod
            def from_spec(cls, spec, read):
                return None

    assert "test_no_reader" not in Term.families
    assert Term.families["squared_derivative"].__name__ == "SquaredDerivative"


def test_the_schema_page_lists_every_family_as_generated():
    page = (ROOT / "docs" / "spec-schema.md").read_text()
    assert schema_text(page) == page, "docs/spec-schema.md is stale: run python docs/generate_schema.py"
    for base in (Term, Constraint):
        for family in base.families:
            assert f"| `{family}` |" in page
