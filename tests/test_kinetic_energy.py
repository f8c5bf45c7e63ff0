"""The kinetic-energy experiment: energy falls with the weight; formulations agree at weight 0;
the Cholesky oracle equals the paper's formula and its value the traditional energy."""

import casadi as ca
import numpy as np
import pytest

from symmo.experiments import kinetic_energy as ke
from symmo.robot import load_robot
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy, TraditionalKineticEnergy

T, DT = 8, 0.1


@pytest.fixture(scope="module")
def rb():
    return load_robot("apollo")


def test_exact_energy_decreases_with_the_weight(rb):
    target, q0 = ke.TARGETS[0], ke.STARTS[1]
    energies = []
    for w in (0.0, 1.0, 500.0):
        term = KineticEnergy(rb, w) if w else None
        r = ke._solve_from(ke.reach_problem(rb, target, T, DT, energy=term).build(), "al-gn", q0)
        assert r.status == "converged" and r.max_violation < 1e-4
        energies.append(ke.kinetic_energy(rb, r.q, DT))
    normalised = (np.array(energies) - energies[-1]) / (energies[0] - energies[-1])
    assert normalised[0] == 1 and normalised[-1] == 0
    assert 0.0 < normalised[1] < 0.5, normalised


def test_formulations_agree_at_weight_zero(rb):
    target, q0 = ke.TARGETS[1], ke.STARTS[0]
    energies = {}
    for name, (cls, solver) in ke.FORMULATIONS.items():
        nlp = ke.reach_problem(rb, target, T, DT, energy=cls(rb, 0.0)).build()
        r = ke._solve_from(nlp, solver, q0)
        assert r.status == "converged"
        energies[name] = ke.kinetic_energy(rb, r.q, DT)
    ref = energies["exact"]
    for name, e in energies.items():
        assert e == pytest.approx(ref, rel=1e-3), (name, energies)


def test_cholesky_oracle_is_the_paper_formula_and_its_value_the_traditional_energy(rb):
    w, dt = 2.0, 0.1
    term = CholeskyKineticEnergy(rb, w)
    trad = TraditionalKineticEnergy(rb, w)
    qs = [ca.SX.sym("a", rb.nq), ca.SX.sym("b", rb.nq)]
    fn = ca.Function("o", qs, list(term.oracle(qs, dt)))
    mass = rb.mass_matrix()
    rng = np.random.default_rng(3)
    for _ in range(3):
        qa = rng.uniform(-1, 1, rb.nq)
        qb = qa + 0.05 * rng.standard_normal(rb.nq)
        qa[7], qb[7] = 0.3, 0.35
        value, grad, hess = (np.asarray(v) for v in fn(qa, qb))
        value = value.item()
        a_prev, a_t = np.asarray(mass(qa)), np.asarray(mass(qb))
        c_prev, c_t = np.linalg.cholesky(a_prev).T, np.linalg.cholesky(a_t).T  # upper, C^T C = A
        off = -c_prev.T @ c_t
        s = w * dt / dt**2
        expected = s * np.block([[a_prev, off], [off.T, a_t]])
        np.testing.assert_allclose(hess, expected, rtol=1e-9, atol=1e-9)
        delta = qb - qa
        np.testing.assert_allclose(
            grad.reshape(-1), s * np.concatenate([-a_prev @ delta, a_t @ delta]), atol=1e-9
        )
        y = np.concatenate([qb, delta / dt])
        trad_value = w * dt * float(ca.Function("c", [ys := ca.SX.sym("y", 2 * rb.nq)], [trad.cost(ys)])(y))
        assert value == pytest.approx(trad_value, rel=1e-12)
        qfull = np.vstack([qa, qb, qb])
        assert value == pytest.approx(w * ke.kinetic_energy(rb, qfull, dt), rel=1e-12)
