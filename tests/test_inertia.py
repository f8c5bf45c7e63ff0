"""Distributional inertia, the Rigid Body Inertial Map and M(q) against Pinocchio."""

import numpy as np
import pinocchio as pin
import pytest

from symmo.model.inertia import (
    cylinder_inertia,
    distributional_inertia,
    inertia_from_distributional,
    principal_axes,
)
from symmo.model.robot import load_robot

N_CONFIGS = 10


@pytest.fixture(scope="module")
def apollo():
    return load_robot("apollo")


def _configs(robot, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.lower_limits, robot.upper_limits, size=(N_CONFIGS, robot.nq))


def _crba(robot, q):
    m = pin.crba(robot.model, robot.data, robot.pinocchio_configuration(q))
    m = np.triu(m) + np.triu(m, 1).T  # Pinocchio fills the upper triangle only
    a = robot.coordinates.A
    return a.T @ m @ a


def test_distributional_inertia_matches_appendix_formula():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(3, 3))
    inertia = x @ x.T + np.eye(3)
    b = distributional_inertia(inertia)
    i = inertia
    ref = np.array(
        [
            [0.5 * (i[1, 1] + i[2, 2] - i[0, 0]), -i[0, 1], -i[0, 2]],
            [-i[1, 0], 0.5 * (i[0, 0] + i[2, 2] - i[1, 1]), -i[1, 2]],
            [-i[2, 0], -i[2, 1], 0.5 * (i[0, 0] + i[1, 1] - i[2, 2])],
        ]
    )
    np.testing.assert_allclose(b, ref, atol=1e-15)
    np.testing.assert_allclose(inertia_from_distributional(b), inertia, atol=1e-14)


def test_distributional_inertia_is_second_moment_of_point_masses():
    # B = sum m u u^T for point masses about their centre of mass.
    rng = np.random.default_rng(1)
    u = rng.normal(size=(20, 3))
    m = rng.uniform(0.1, 1.0, size=20)
    u -= (m[:, None] * u).sum(0) / m.sum()
    inertia = sum(mi * (ui @ ui * np.eye(3) - np.outer(ui, ui)) for mi, ui in zip(m, u, strict=True))
    np.testing.assert_allclose(
        distributional_inertia(inertia), (m[:, None, None] * u[:, :, None] * u[:, None, :]).sum(0)
    )


def test_paper_cylinder_b_values():
    # Upper arm / forearm of the paper's experiment: 9 kg, l = 0.5 m, r = 0.12 m.
    b, e = principal_axes(cylinder_inertia(9.0, 0.5, 0.12))
    np.testing.assert_allclose(b, [0.1875, 0.0324, 0.0324], atol=1e-15)
    np.testing.assert_allclose(abs(e[:, 0]), [0, 0, 1], atol=1e-12)  # b_1 along the long axis
    assert np.linalg.det(e) == pytest.approx(1.0)


def test_principal_axes_of_rotated_body():
    rot = pin.exp3(np.array([0.3, -0.5, 0.9]))
    inertia = rot @ np.diag([0.1, 0.2, 0.25]) @ rot.T
    b, e = principal_axes(inertia)
    np.testing.assert_allclose(b, [0.175, 0.075, 0.025], atol=1e-14)  # 1/2 tr I - I_ii, descending
    np.testing.assert_allclose(e @ np.diag(b) @ e.T, distributional_inertia(inertia), atol=1e-14)


def test_apollo_link_inertias_are_the_papers(apollo):
    for link, mass in [("link_3", 9.0), ("link_5", 9.0), ("palm", 0.9)]:
        b, e = apollo.bodies[link].principal
        assert apollo.bodies[link].mass == mass
        np.testing.assert_allclose(b, mass / 9.0 * np.array([0.1875, 0.0324, 0.0324]), atol=1e-12)
        np.testing.assert_allclose(abs(e[:, 0]), [0, 0, 1], atol=1e-12)


def test_mass_matrix_matches_crba(apollo):
    fn = apollo.mass_matrix()
    for q in _configs(apollo):
        np.testing.assert_allclose(fn(q).full(), _crba(apollo, q), atol=1e-10, rtol=0)


def test_inertial_map_pulls_back_to_mass_matrix(apollo):
    phi = apollo.inertial_map()
    assert phi.dim == 12 * len(apollo.moving_body_names)
    for q in _configs(apollo, seed=1):
        j = phi.jacobian(q)
        np.testing.assert_allclose(j.T @ j, _crba(apollo, q), atol=1e-9, rtol=0)


def test_kinetic_energy_matches_pinocchio(apollo):
    rng = np.random.default_rng(2)
    fn = apollo.mass_matrix()
    for q in _configs(apollo, seed=2):
        qd = rng.normal(size=apollo.nq)
        qp = apollo.pinocchio_configuration(q)
        ref = pin.computeKineticEnergy(apollo.model, apollo.data, qp, apollo.coordinates.A @ qd)
        assert 0.5 * qd @ fn(q).full() @ qd == pytest.approx(ref, rel=1e-12, abs=1e-12)
        zd = apollo.inertial_map().jacobian(q) @ qd
        assert 0.5 * zd @ zd == pytest.approx(ref, rel=1e-12, abs=1e-12)


def test_mass_matrix_positive_definite_everywhere(apollo):
    fn = apollo.mass_matrix()
    rng = np.random.default_rng(3)
    qs = np.vstack([np.zeros(apollo.nq), apollo.lower_limits, apollo.upper_limits])
    qs = np.vstack([qs, rng.uniform(apollo.lower_limits, apollo.upper_limits, size=(50, apollo.nq))])
    worst = min(np.linalg.eigvalsh(fn(q).full()).min() for q in qs)
    assert worst > 1e-4  # kg m^2: chol(M) is well conditioned enough for the Cholesky approximation


def test_com_matches_pinocchio(apollo):
    for q in _configs(apollo, seed=4):
        ref = pin.centerOfMass(apollo.model, apollo.data, apollo.pinocchio_configuration(q))
        np.testing.assert_allclose(apollo.com()(q), ref, atol=1e-12)
        jref = pin.jacobianCenterOfMass(apollo.model, apollo.data, apollo.pinocchio_configuration(q))
        np.testing.assert_allclose(apollo.com().jacobian(q), jref @ apollo.coordinates.A, atol=1e-10)


def test_body_com_of_upper_arm_is_segment_midpoint(apollo):
    np.testing.assert_allclose(apollo.com("link_3")(np.zeros(apollo.nq)), [0, 0, 0.51], atol=1e-12)
