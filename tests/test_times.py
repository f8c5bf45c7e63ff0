"""Time sets: resolution, spec round trips, and errors that list the allowed forms."""

import json

import pytest

from symmo.errors import SpecError
from symmo.problem import times
from symmo.problem.times import TimeSet, parse

T = 8

RESOLVE_CASES = [
    ("all", list(range(1, T + 1))),
    ("free", list(range(1, T + 2))),
    ("last", [T]),
    ("end", [T, T + 1]),
    (3, [3]),
    ({"at": 5}, [5]),
    ({"range": [2, 4]}, [2, 3, 4]),
    ({"fraction": 0.75}, [6]),
    ({"fraction": 0.8}, [6]),  # floor(6.4)
    ({"fraction": 1.0}, [T]),
    ({"steps": [4, 2, 2, 9]}, [2, 4, 9]),
    ([1, 7], [1, 7]),
    ((3,), [3]),
]


@pytest.mark.parametrize(("spec", "expected"), RESOLVE_CASES)
def test_each_spec_form_resolves(spec, expected):
    assert parse(spec).resolve(T) == expected


@pytest.mark.parametrize(("spec", "expected"), RESOLVE_CASES)
def test_spec_round_trips_through_json(spec, expected):
    ts = parse(spec)
    back = parse(json.loads(json.dumps(ts.to_spec())))
    assert back == ts
    assert back.resolve(T) == expected


def test_constructors_and_constants():
    assert times.ALL == TimeSet("all") and times.FREE.kind == "free" and times.LAST.kind == "last"
    assert times.at(4).resolve(T) == [4]
    assert times.between(2, 3).resolve(T) == [2, 3]
    assert times.fraction(0.5).resolve(T) == [4]
    assert times.steps([5, 1]).resolve(T) == [1, 5]
    ts = times.at(2)
    assert parse(ts) is ts
    assert times.between(1, 2).to_spec() == {"range": [1, 2]}
    assert times.steps([3, 1]).to_spec() == {"steps": [3, 1]}
    assert times.at(2).to_spec() == {"at": 2}
    assert times.LAST.to_spec() == "last"


BAD_FORMS = ["everything", True, 2.5, None, {"at": 1, "range": [1, 2]}, {"when": 3}, [1, "2"], {}]


@pytest.mark.parametrize("spec", BAD_FORMS)
def test_bad_forms_raise_listing_allowed_forms(spec):
    with pytest.raises(SpecError) as info:
        parse(spec)
    msg = str(info.value)
    for form in (
        "'all'",
        "'free'",
        "'last'",
        "{'at': t}",
        "{'range': [a, b]}",
        "{'fraction': f}",
        "{'steps'",
    ):
        assert form in msg


@pytest.mark.parametrize(
    "spec", [{"at": 0}, {"at": T + 2}, {"range": [0, 3]}, {"steps": [1, T + 5]}, {"fraction": 0.0}, -1]
)
def test_steps_outside_horizon_raise(spec):
    with pytest.raises(SpecError, match=rf"outside 1\.\.{T + 1} for T={T}"):
        parse(spec).resolve(T)


def test_free_suffix_step_is_allowed():
    assert parse({"at": T + 1}).resolve(T) == [T + 1]


def test_bad_constructor_arguments_raise():
    with pytest.raises(SpecError, match=r"\[0, 1\]"):
        times.fraction(1.5)
    with pytest.raises(SpecError, match="empty"):
        times.between(4, 2)
    with pytest.raises(SpecError, match="empty"):
        parse({"range": [5, 1]})
    with pytest.raises(SpecError, match="nonempty list of integer steps"):
        times.steps([])
