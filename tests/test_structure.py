"""Compile once, solve many: the structure cache, no compile per instance, compiled == reference."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import symmo
from problems import build_problem
from symmo.codegen import gcc
from symmo.evaluators import structure as structure_module
from symmo.evaluators.oracle import CliqueOracle
from symmo.evaluators.trajectory import ipopt_functions

pytestmark = pytest.mark.gcc


def test_structure_key_ignores_values_and_sees_structure():
    a, b = build_problem("grasp_cylinder"), build_problem("grasp_cylinder")
    moved = a.with_parameters({"can.center": [0.72, -0.28, 0.46], "config_vel_acc.weight": 5.0})
    key = structure_module.structure_key
    assert key(a) == key(b) == key(moved)
    assert key(build_problem("grasp_cylinder", T=31)) != key(a)
    assert key(build_problem("reach")) != key(a)


def test_the_code_version_reads_the_emitting_modules_only():
    from pathlib import Path

    from symmo.evaluators.structure_key import _outside_emission

    for kept in (
        "evaluators/roles.py",
        "planning/structure.py",
        "planning/goal.py",
        "constraints/collision.py",
    ):
        assert not _outside_emission(Path(kept)), kept
    for left in ("cli/main.py", "solvers/al_newton.py", "planning/plan.py", "planning/judge.py"):
        assert _outside_emission(Path(left)), left
    assert not _outside_emission(Path("planning/planner.py"))  # a name that only starts alike


def test_parameter_changes_run_no_compiler(compiled):
    nlp = build_problem("grasp_cylinder").build()
    first = symmo.solve(nlp, "al-gn")
    assert first.converged and nlp.structure.is_compiled("newton:gauss_newton:1")
    before = gcc.compiler_runs()
    center = np.asarray(nlp.parameters["object.center"])
    for k in range(3):
        params = {"can.center": center + [0.01 * k, 0.0, 0.0], "q0": nlp.q0 + 0.01}
        assert symmo.solve(nlp, "al-gn", params=params).converged
    rebuilt = build_problem("grasp_cylinder").build()  # a new Problem object of the same structure
    assert rebuilt.structure is nlp.structure
    symmo.solve(rebuilt, "al-gn")
    assert gcc.compiler_runs() == before


def test_compiled_equals_reference(compiled):
    problem = build_problem("grasp_cylinder")
    fast, ref = problem.build(), problem.build(evaluator="reference")
    rng = np.random.default_rng(0)
    x = fast.x0 + 0.1 * rng.standard_normal(fast.n)
    lam_g, lam_h = rng.random(fast.m_g), rng.standard_normal(fast.m_h)
    a, b = fast.kkt(x, lam_g, lam_h), ref.kkt(x, lam_g, lam_h)
    for key in ("f", "grad_f", "g", "h", "grad_lagrangian"):
        np.testing.assert_allclose(a[key], b[key], rtol=1e-10, atol=1e-10)
    for kind in ("gauss_newton", "exact"):
        np.testing.assert_allclose(fast.hessian(x, kind).toarray(), ref.hessian(x, kind).toarray(), atol=1e-9)
    for name in ("al-gn", "al-exact"):
        oracles = [symmo.solvers.make_solver(name).setup(n)._oracle for n in (fast, ref)]
        assert oracles[0].evaluator == "compiled" and oracles[1].evaluator == "reference"
        outs = [o(x, lam_g, lam_h, 30.0) for o in oracles]
        for key in ("L", "grad", "ab", "g", "h"):
            np.testing.assert_allclose(outs[0][key], outs[1][key], rtol=1e-10, atol=1e-9)


def test_ipopt_on_compiled_functions_equals_ipopt_on_the_vm(compiled):
    nlp = build_problem("reach").build()
    fast = symmo.solve(nlp, "ipopt-exact")
    ref = symmo.solve(nlp, "ipopt-exact", options={"evaluator": "reference"})
    assert fast.converged and ref.converged
    assert fast.iterations == ref.iterations
    np.testing.assert_allclose(fast.x, ref.x, atol=1e-9)


def test_ipopt_functions_match_the_numeric_assembly(compiled):
    nlp = build_problem("grasp_cylinder").build()
    fns = ipopt_functions(nlp.structure, "compiled", "gauss_newton")
    rng = np.random.default_rng(1)
    x = nlp.x0 + 0.1 * rng.standard_normal(nlp.n)
    p = np.concatenate([nlp.q0, nlp.P])
    f, grad = fns["grad_f"](x, p)
    np.testing.assert_allclose(float(f), nlp.objective(x), rtol=1e-12)
    np.testing.assert_allclose(np.asarray(grad).ravel(), nlp.gradient(x), atol=1e-10)
    g, jac = fns["jac_g"](x, p)
    jg, jh = nlp.constraint_jacobians(x)
    np.testing.assert_allclose(np.asarray(jac.full()), np.vstack([jg.toarray(), jh.toarray()]), atol=1e-10)
    gg, hh = nlp.constraints(x)
    np.testing.assert_allclose(np.asarray(g).ravel(), np.concatenate([gg, hh]), atol=1e-12)
    lam = rng.standard_normal(nlp.m_g + nlp.m_h)
    upper = np.asarray(fns["hess_lag"](x, p, 0.7, lam).full())
    full = np.triu(upper) + np.triu(upper, 1).T
    expect = 0.7 * nlp.hessian(x, "gauss_newton").toarray()
    expect += nlp.constraint_curvature(x, lam[: nlp.m_g], lam[nlp.m_g :]).toarray()
    np.testing.assert_allclose(full, expect, atol=1e-9)


_CHILD = textwrap.dedent(
    """
    import json, sys
    from problems import build_problem
    from symmo.codegen import gcc
    import symmo
    nlp = build_problem("reach").build()
    result = symmo.solve(nlp, "al-gn")
    print(json.dumps({"compiles": gcc.compiler_runs(), "emitted": nlp.structure.emitted,
                      "converged": result.converged, "objective": result.objective}))
    """
)


def _child(cache) -> dict:
    env = dict(os.environ, SYMMO_CACHE_DIR=str(cache), SYMMO_EVALUATOR="compiled")
    done = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, env=env, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_new_process_reuses_the_disk_cache_without_emitting(tmp_path, compiled):
    first = _child(tmp_path)
    assert first["compiles"] > 0 and first["emitted"] and first["converged"]
    second = _child(tmp_path)
    assert second == {**first, "compiles": 0, "emitted": False}


def test_a_corrupt_structure_record_is_rebuilt(tmp_path, compiled, fault_case):
    _child(tmp_path)
    for record in (tmp_path / "structures").glob("*.json"):
        record.write_text("{not json")
    again = _child(tmp_path)
    assert again["converged"] and again["emitted"] and again["compiles"] == 0  # the libraries were fine
    fault_case("a corrupted library or structure record")


def test_an_oracle_is_compiled_only_while_compilation_is_on(compiled, monkeypatch):
    """SYMMO_EVALUATOR=reference evaluates in the VM even when this process compiled the structure before."""
    nlp = build_problem("reach", T=3).build()
    assert CliqueOracle(nlp.structure, evaluator="compiled").evaluator == "compiled"
    monkeypatch.setenv("SYMMO_EVALUATOR", "reference")
    assert CliqueOracle(nlp.structure, evaluator="compiled").evaluator == "reference"


def test_auto_solves_in_the_vm_at_once_and_compiled_after_the_background_compile(compiled, tmp_path):
    """evaluator="auto": the first solve does not wait for gcc; the solve after it runs compiled, equal."""
    problem = build_problem("reach", T=7)  # a structure no other test builds
    nlp = problem.build(evaluator="auto", cache_dir=str(tmp_path))
    before = gcc.compiler_runs()
    first = symmo.solve(nlp, "al-gn")
    assert first.converged and first.evaluator == "reference"
    assert nlp.structure.wait_for_background(timeout=300)
    assert gcc.compiler_runs() > before  # gcc ran, in the background
    second = symmo.solve(nlp, "al-gn")
    assert second.evaluator == "compiled" and second.iterations == first.iterations
    np.testing.assert_allclose(second.x, first.x, atol=1e-9)
    ipopt = symmo.solve(nlp, "ipopt-gn")  # its roles compile in the background too
    assert ipopt.converged and ipopt.evaluator == "reference"
    nlp.structure.wait_for_background(timeout=300)
    assert symmo.solve(nlp, "ipopt-gn").evaluator == "compiled"
    # another NLP of this structure runs compiled from its first solve
    again = problem.with_parameters({"q0": nlp.q0 + 0.01}).build(evaluator="auto", cache_dir=str(tmp_path))
    assert symmo.solve(again, "al-gn").evaluator == "compiled"


def test_a_background_compile_is_not_cut_by_a_foreground_time_limit(compiled, monkeypatch):
    """The compile deadline is per thread: a solve's time limit never reaches the background's gcc."""
    seen = []
    real = gcc.run_compiler

    def spy(command):
        seen.append(getattr(gcc._DEADLINE, "at", None))
        return real(command)

    monkeypatch.setattr(gcc, "run_compiler", spy)
    with gcc.compile_deadline(30.0):
        import threading

        thread = threading.Thread(target=lambda: seen.append(getattr(gcc._DEADLINE, "at", None)))
        thread.start()
        thread.join()
        assert getattr(gcc._DEADLINE, "at", None) is not None
    assert seen == [None]
