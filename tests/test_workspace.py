"""The latent workspace geometry map: pullback metric grows toward obstacles; Jacobian vs FD."""

import numpy as np
import pytest

from symmo.errors import SpecError
from symmo.maps.geometry import Cylinder, Sphere
from symmo.maps.workspace import geometry_expression, pullback_metric, workspace_geometry_map
from symmo.model.robot import load_robot

CYL = [Cylinder([0.5, 0.0, 0.5], [0, 0, 1], 0.02), Cylinder([0.3, -0.3, 0.5], [0, 0, 1], 0.02)]


def test_pullback_metric_grows_toward_each_obstacle():
    for c in CYL:
        top = []
        for d in (0.3, 0.15, 0.08, 0.04, 0.01):
            p = c.center + np.array([0.0, 1.0, 0.0]) * (c.radius + d)
            eig = np.linalg.eigvalsh(pullback_metric(CYL, p))
            top.append(eig[-1])
            assert eig[0] >= 1 - 1e-9  # never shrinks distances
        assert np.all(np.diff(top) > 0), top
        assert top[-1] > 5 and top[0] < 1.01
    # Along the normal the stretch is exactly 1 + alpha^2 exp(-2d/sigma) / sigma^2 (far from the other).
    c = Sphere([0, 0, 0], 0.1)
    p = np.array([0.15, 0, 0])
    g = pullback_metric([c], p, strength=0.1, length_scale=0.05)
    assert g[0, 0] == pytest.approx(1 + 0.1**2 * np.exp(-2 * 0.05 / 0.05) / 0.05**2, rel=1e-6)


def test_task_map_jacobian_matches_finite_differences():
    rb = load_robot("apollo")
    m = workspace_geometry_map(rb.position("palm"), CYL)
    assert m.dim == 9
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = rng.uniform(-1, 1, rb.nq)
        jac = m.jacobian(q)
        fd = np.zeros_like(jac)
        for i in range(rb.nq):
            e = np.zeros(rb.nq)
            e[i] = 1e-6
            fd[:, i] = (m(q + e) - m(q - e)) / 2e-6
        np.testing.assert_allclose(jac, fd, atol=1e-6)
    np.testing.assert_allclose(m(np.zeros(8))[:3], rb.position("palm")(np.zeros(8)))
    assert m.spec["map"] == "workspace_geometry" and len(m.spec["obstacles"]) == 2


def test_bad_arguments_are_rejected():
    rb = load_robot("apollo")
    with pytest.raises(SpecError, match="3-D"):
        workspace_geometry_map(rb.identity(), CYL)
    with pytest.raises(SpecError, match="strength"):
        workspace_geometry_map(rb.position("palm"), CYL, strength=0)
    assert geometry_expression is not None
