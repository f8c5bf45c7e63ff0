"""Lane kernels (four steps per instruction) equal CasADi's VM, operation by operation."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from problems import build_problem
from symmo.codegen import compiled, gcc, lanes
from symmo.evaluators import roles
from symmo.evaluators.oracle import CliqueOracle

pytestmark = pytest.mark.gcc

_COUNTER = itertools.count()
#: Inputs that reach every branch: signs, zeros, NaN, infinities, large and tiny values.
EDGE = [0.0, -0.0, 1.0, -1.0, 0.5, -2.5, 3.0, np.nan, np.inf, -np.inf, 1e300, -1e-300]


def _kernel(fn: ca.Function, steps: int, cache) -> lanes.LaneKernel:
    name = f"lanes_test_{next(_COUNTER)}"
    source = lanes.lane_source(fn, name)
    _, _, (path,) = compiled.compile_batch([], [(name, source, roles.LANE_FLAGS)], cache_dir=cache)
    return lanes.LaneKernel(name, path, steps)


def _run(kernel: lanes.LaneKernel, fn: ca.Function, inputs: list[np.ndarray]) -> list[np.ndarray]:
    outputs = [np.zeros(fn.nnz_out(j) * kernel.steps) for j in range(fn.n_out())]
    _, evaluate = kernel.bind(inputs, outputs)
    assert evaluate() == 0
    return outputs


def _vm(fn: ca.Function, steps: int, inputs: list[np.ndarray]) -> list[np.ndarray]:
    mapped = fn.map(steps, "serial")
    args = [ca.DM(x.reshape(steps, -1).T) for x in inputs]
    out = mapped(*args)
    out = out if isinstance(out, (list, tuple)) else [out]
    return [np.asarray(o.nonzeros()) for o in out]  # step after step, as the kernel writes


def _assert_same(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x, y, rtol=1e-15, atol=0.0, equal_nan=True)


UNARY = {
    "neg": lambda a: -a,
    "sq": lambda a: a**2,
    "twice": lambda a: 2 * a,
    "inv": lambda a: 1 / a,
    "sqrt": ca.sqrt,
    "sin": ca.sin,
    "cos": ca.cos,
    "tan": ca.tan,
    "asin": ca.asin,
    "acos": ca.acos,
    "atan": ca.atan,
    "exp": ca.exp,
    "log": ca.log,
    "fabs": ca.fabs,
    "sign": ca.sign,
    "floor": ca.floor,
    "ceil": ca.ceil,
    "erf": ca.erf,
    "sinh": ca.sinh,
    "cosh": ca.cosh,
    "tanh": ca.tanh,
    "asinh": ca.asinh,
    "acosh": ca.acosh,
    "atanh": ca.atanh,
    "log1p": ca.log1p,
    "expm1": ca.expm1,
    "not": ca.logic_not,
    "constpow": lambda a: a**2.5,
}
BINARY = {
    "add": lambda a, b: a + b,
    "sub": lambda a, b: a - b,
    "mul": lambda a, b: a * b,
    "div": lambda a, b: a / b,
    "lt": lambda a, b: a < b,
    "le": lambda a, b: a <= b,
    "eq": lambda a, b: a == b,
    "ne": lambda a, b: a != b,
    "and": ca.logic_and,
    "or": ca.logic_or,
    "fmax": ca.fmax,
    "fmin": ca.fmin,
    "pow": lambda a, b: a**b,
    "atan2": ca.atan2,
    "fmod": ca.fmod,
    "copysign": ca.copysign,
    "hypot": ca.hypot,
    "if_else_zero": lambda a, b: ca.if_else(a, b, 0),
    "if_else": lambda a, b: ca.if_else(a > b, a * b, b - 1.5),
}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("lanes-cache")


def test_every_operation_equals_the_vm_on_edge_values(cache):
    """All pairs of edge values through every unary and binary operation, on 1..9 steps."""
    a, b = ca.SX.sym("a"), ca.SX.sym("b")
    outs = [f(a) for f in UNARY.values()] + [f(a, b) for f in BINARY.values()]
    fn = ca.Function("ops", [a, b], [ca.vertcat(*outs)])
    pairs = np.array(list(itertools.product(EDGE, EDGE)))
    for steps in (1, 3, 4, 5, 9, len(pairs)):
        kernel = _kernel(fn, steps, cache)
        for start in range(0, len(pairs) - steps + 1, max(steps, 37)):
            chunk = pairs[start : start + steps]
            inputs = [np.ascontiguousarray(chunk[:, 0]), np.ascontiguousarray(chunk[:, 1])]
            with np.errstate(all="ignore"):
                _assert_same(_run(kernel, fn, inputs), _vm(fn, steps, inputs))


def test_constants_and_several_inputs_and_outputs(cache):
    x, p = ca.SX.sym("x", 3), ca.SX.sym("p", 2)
    y = ca.vertcat(x[0] * p[0] + 0.1, np.inf * (x[1] > 5), -0.0 * x[2], np.nan + x[0], 1e-300 * p[1])
    fn = ca.Function("consts", [x, p], [y, ca.jacobian(y, x), ca.sumsqr(x)])
    rng = np.random.default_rng(0)
    steps = 7
    inputs = [rng.normal(size=3 * steps) * 4, rng.normal(size=2 * steps)]
    _assert_same(_run(_kernel(fn, steps, cache), fn, inputs), _vm(fn, steps, inputs))


_LEAVES = st.sampled_from(["x0", "x1", "x2", "c"])


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_random_expressions_equal_the_vm(cache, seed):
    """A random expression DAG of arithmetic, comparisons and functions, as CSE leaves it."""
    rng = np.random.default_rng(seed)
    x = ca.SX.sym("x", 3)
    pool = [x[0], x[1], x[2], ca.SX(float(rng.normal()))]
    safe_unary = [ca.sin, ca.cos, ca.tanh, ca.fabs, ca.sign, lambda a: a**2, lambda a: -a, ca.atan]
    binary = [
        lambda a, b: a + b,
        lambda a, b: a - b,
        lambda a, b: a * b,
        lambda a, b: a / (1 + b**2),
        ca.fmax,
        ca.fmin,
        lambda a, b: ca.if_else(a < b, a, b * 0.5),
    ]
    for _ in range(60):
        if rng.random() < 0.3:
            pool.append(safe_unary[rng.integers(len(safe_unary))](pool[rng.integers(len(pool))]))
        else:
            i, j = rng.integers(len(pool), size=2)
            pool.append(binary[rng.integers(len(binary))](pool[i], pool[j]))
    out = ca.vertcat(*pool[-10:])
    fn = ca.Function("random", [x], [out, ca.jacobian(out, x)], {"cse": True})
    steps = int(rng.integers(1, 11))
    inputs = [rng.normal(size=3 * steps) * 3]
    _assert_same(_run(_kernel(fn, steps, cache), fn, inputs), _vm(fn, steps, inputs))


def test_unsupported_functions_are_refused():
    x = ca.MX.sym("x")
    with pytest.raises(lanes.UnsupportedOperation, match="not an SX function"):
        lanes.lane_source(ca.Function("mx", [x], [2 * x]), "k")
    a = ca.SX.sym("a")
    with pytest.raises(lanes.UnsupportedOperation, match="ERFINV"):
        lanes.lane_source(ca.Function("erfinv", [a], [ca.erfinv(a)]), "k")


def test_bind_checks_the_buffers(cache):
    a = ca.SX.sym("a", 2)
    fn = ca.Function("small", [a], [3 * a])
    kernel = _kernel(fn, 5, cache)
    assert kernel.nnz_in == [2] and kernel.nnz_out == [2]
    with pytest.raises(ValueError, match="sizes"):
        kernel.bind([np.zeros(9)], [np.zeros(10)])
    with pytest.raises(ValueError, match="inputs"):
        kernel.bind([np.zeros(10), np.zeros(10)], [np.zeros(10)])
    with pytest.raises(ValueError, match="sizes"):
        kernel.bind([np.zeros(10, dtype=np.float32)], [np.zeros(10)])


def test_a_corrupted_library_does_not_load(cache, fault_case):
    a = ca.SX.sym("a")
    name = "lanes_corrupt"
    source = lanes.lane_source(ca.Function("c", [a], [a + 1]), name)
    _, _, (path,) = compiled.compile_batch([], [(name, source, roles.LANE_FLAGS)], cache_dir=cache)
    assert lanes.load_kernel(name, path, 3) is not None
    path.write_bytes(path.read_bytes() + b"\0")
    assert lanes.load_kernel(name, path, 3) is None
    fault_case("a corrupted library or structure record")


@pytest.mark.slow
def test_the_grasp_evaluates_its_long_groups_by_lanes(compiled):
    """The cylinder grasp's many-step groups run lane kernels (its obstacle curvature too); its
    one-step groups CasADi's C."""
    nlp = build_problem("grasp_cylinder").build()
    oracle = CliqueOracle(nlp.structure, "gauss_newton", True, "compiled")
    assert oracle.evaluator == "compiled"
    groups = nlp.structure.groups
    for role in ("newton:gauss_newton:1", "merit"):
        fns = nlp.structure.functions(role, "compiled")
        kinds = [(len(g.steps), isinstance(fn, lanes.LaneKernel)) for g, fn in zip(groups, fns, strict=True)]
        assert all(is_lane == (steps >= roles.FAST_STEPS) for steps, is_lane in kinds), (role, kinds)
        assert any(is_lane for _, is_lane in kinds)
    curvature = nlp.structure.functions("active_curvature:gauss_newton", "compiled")
    assert any(isinstance(fn, lanes.LaneKernel) for fn in curvature)


def test_a_step_too_large_for_plain_c_is_still_a_lane_kernel():
    x = ca.SX.sym("x")
    e = x
    for _ in range(roles.MAX_INSTRUCTIONS // 2 + 1000):  # two instructions a round
        e = e * e + x
    fn = ca.Function("big", [x], [e])
    assert roles.MAX_INSTRUCTIONS < fn.n_instructions() <= roles.MAX_LANE_INSTRUCTIONS
    assert roles.compile_flags(fn, "newton:gauss_newton:0", 30) is None  # plain C: left in the VM
    assert roles.uses_lanes(fn, "newton:gauss_newton:0", 30)  # a lane kernel compiles it
    assert not roles.uses_lanes(fn, "newton:gauss_newton:0", roles.FAST_STEPS - 1)
    assert not roles.uses_lanes(fn, "residual", 30)


def test_a_kernel_of_many_parts_compiles_unit_by_unit_to_the_same_values(cache, monkeypatch):
    """Parts spread over several translation units (compiled side by side, then linked)
    evaluate exactly as CasADi's VM does, and the library is one entry with one sidecar."""
    monkeypatch.setattr(lanes, "PART_STATEMENTS", 7)
    monkeypatch.setattr(lanes, "UNIT_PARTS", 3)
    x = ca.SX.sym("x", 5)
    y = x
    for k in range(12):  # a chain of about 120 instructions: 17 parts in 6 units
        y = ca.sin(y * (k + 1)) + ca.fmax(y[::-1], 0.1 * k) - ca.sqrt(ca.fabs(y) + 1)
    fn = ca.Function("chain", [x], [y, ca.sum1(y)])
    name = f"lanes_units_{next(_COUNTER)}"
    source = lanes.lane_source(fn, name)
    units = gcc.split_units(source)
    assert len(units) >= 4 and all(name in unit for unit in units)
    before = gcc.compiler_runs()
    _, _, (path,) = compiled.compile_batch([], [(name, source, roles.LANE_FLAGS)], cache_dir=cache)
    assert gcc.compiler_runs() - before == len(units) + 1  # each unit, then the link
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".build-")]
    kernel = lanes.LaneKernel(name, path, 7)
    inputs = [np.random.default_rng(3).normal(size=5 * 7)]
    _assert_same(_run(kernel, fn, inputs), _vm(fn, 7, inputs))
