"""The kinetic-energy experiment: energy falls with the weight; formulations agree at weight 0;
the neutral quadrature converges to the integral; the curvature diagnostics; the plot; the
Cholesky oracle equals the paper's formula and its value the traditional energy."""

import casadi as ca
import matplotlib.image as mpimg
import numpy as np
import pytest

from symmo.experiments import energy_measures as em
from symmo.experiments import kinetic_energy as ke
from symmo.model.robot import load_robot
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy, TraditionalKineticEnergy

T, DT = 8, 0.1


@pytest.fixture(scope="module")
def rb():
    return load_robot("apollo")


def test_exact_energy_decreases_with_the_weight(rb):
    target, q0 = ke.TARGETS[0], ke.STARTS[1]
    energies = []
    for w in (0.0, 1.0, ke.WEIGHTS[3], 500.0):
        term = KineticEnergy(rb, w) if w else None
        r = ke._solve_from(ke.reach_problem(rb, target, T, DT, energy=term).build(), "al-gn", q0)
        assert r.status == "converged" and r.max_violation < 1e-4, (w, r.status)
        energies.append(em.kinetic_energy(rb, r.q, DT))
    energies = np.array(energies)
    # measured energies, not the normalisation (which is 1 and 0 at its ends by construction)
    assert np.all(np.diff(energies) < 0), energies
    assert energies[-1] < 0.8 * energies[0], energies  # measured here: 0.71 of the weight-0 energy
    normalised = (energies - energies[-1]) / (energies[0] - energies[-1])
    assert 0.0 < normalised[1] < 0.5, normalised


def test_neutral_quadrature_converges_to_the_integral(rb):
    # A curved, fast motion so that M(q) varies inside each interval.
    q = np.linspace(ke.STARTS[1], ke.STARTS[2], 6)
    q = np.vstack([q, q[-1]])  # q_0 .. q_{T+1}, T = 5
    dt = 0.2
    reference = em.kinetic_energy(rb, q, dt, substeps=512)
    errors = [abs(em.kinetic_energy(rb, q, dt, substeps=s) - reference) for s in (2, 4, 8, 16)]
    # midpoint rule: error ~ S^-2, so each doubling divides it by about 4
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    assert np.all((ratios > 3.5) & (ratios < 4.5)), ratios
    assert errors[2] / reference < 2e-3  # the default 8 substeps
    # the slow, obviously-correct reference: a Python loop over substeps
    mass, total = rb.mass_matrix(), 0.0
    for t in range(1, q.shape[0] - 1):
        qd = (q[t] - q[t - 1]) / dt
        for k in range(8):
            qs = q[t - 1] + (k + 0.5) / 8 * (q[t] - q[t - 1])
            total += 0.5 * float(qd @ np.asarray(mass(qs)) @ qd) * dt / 8
    assert em.kinetic_energy(rb, q, dt) == pytest.approx(total, rel=1e-12)
    # one substep at the interval midpoint differs from the knot rule of the traditional term
    assert em.kinetic_energy(rb, q, dt, substeps=1) != pytest.approx(
        em.knot_kinetic_energy(rb, q, dt), rel=1e-3
    )


def test_curvature_diagnostics_against_a_direct_computation(rb):
    target, q0 = ke.TARGETS[1], ke.STARTS[0]
    nlp = ke.reach_problem(rb, target, T, DT, energy=KineticEnergy(rb, 10.0)).build()
    r = ke._solve_from(nlp, "al-exact", q0)
    assert r.status == "converged"
    diag = ke.curvature_diagnostics(nlp, r.x)
    exact, gn = nlp.hessian(r.x, "exact").toarray(), nlp.hessian(r.x, "gauss_newton").toarray()
    # largest generalised eigenvalue = max Rayleigh quotient of H against the GN metric
    chol = np.linalg.cholesky(gn)
    inv = np.linalg.inv(chol)
    assert diag["max_generalised_eigenvalue"] == pytest.approx(
        np.linalg.eigvalsh(inv @ exact @ inv.T)[-1], rel=1e-8
    )
    d = nlp.block_size
    first = np.linalg.norm(exact[:d, :d] - gn[:d, :d]) / np.linalg.norm(exact[:d, :d])
    assert diag["block_frobenius_error_max"] >= first
    # the paper's block measure is small while the worst direction's curvature ratio is not
    assert diag["block_frobenius_error_mean"] < 0.05
    assert diag["max_generalised_eigenvalue"] > 1.5
    assert sum(diag["top_mode_joint_share"]) == pytest.approx(1.0, abs=1e-2)


def test_plot_is_a_png_that_opens(tmp_path):
    n = np.array([[0.5, 0.0], [0.3, 0.1]])
    normalised = {"exact": n, "cholesky": n + 0.1, "traditional": n}
    out = {"weights": [0.0, 1.0, 500.0]}
    for name in ke.FORMULATIONS:
        failed = [1] if name == "cholesky" else []
        out[name] = {
            "iterations_median": [10.0, 20.0],
            "normalised": normalised[name].tolist(),
            "failed_trials": failed,
        }
    path = ke.plot(out, tmp_path / "ke.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    image = mpimg.imread(path)
    assert image.shape[0] > 200 and image.shape[1] > 500


@pytest.mark.slow
def test_formulations_agree_at_weight_zero(rb):
    target, q0 = ke.TARGETS[1], ke.STARTS[0]
    energies = {}
    for name, (cls, solver) in ke.FORMULATIONS.items():
        nlp = ke.reach_problem(rb, target, T, DT, energy=cls(rb, 0.0)).build()
        r = ke._solve_from(nlp, solver, q0)
        assert r.status == "converged"
        energies[name] = em.kinetic_energy(rb, r.q, DT)
    ref = energies["exact"]
    for name, e in energies.items():
        assert e == pytest.approx(ref, rel=1e-3), (name, energies)


def test_cholesky_oracle_is_the_paper_formula_and_its_value_the_traditional_energy(rb):
    w, dt = 2.0, 0.1
    term = CholeskyKineticEnergy(rb, w)
    trad = TraditionalKineticEnergy(rb, w)
    qs = [ca.SX.sym("a", rb.nq), ca.SX.sym("b", rb.nq)]
    fn = ca.Function("o", qs, list(term.derivatives(qs, dt)))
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
        assert value == pytest.approx(w * em.knot_kinetic_energy(rb, qfull, dt), rel=1e-12)
