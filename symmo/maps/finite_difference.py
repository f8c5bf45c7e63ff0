r"""Finite-difference stencils on k-order cliques.

The k-th derivative at time t is taken on the clique
:math:`(z_{t+a}, \ldots, z_{t+b})` with :math:`a = -\lceil k/2 \rceil` and
:math:`b = \lfloor k/2 \rfloor`:

.. math::

    D^{(1)} z_t = \frac{z_t - z_{t-1}}{\Delta t}, \qquad
    D^{(2)} z_t = \frac{z_{t+1} - 2 z_t + z_{t-1}}{\Delta t^2}, \qquad
    D^{(3)} z_t = \frac{z_{t+1} - 3 z_t + 3 z_{t-1} - z_{t-2}}{\Delta t^3}.

Velocity is the backward difference (the paper's :math:`\frac{1}{\Delta t}[-I, I, 0]`),
acceleration is centred (:math:`\frac{1}{\Delta t^2}[I, -2I, I]`), so a term at
t = T reaches the free suffix :math:`q_{T+1}`. Configurations before :math:`q_0`
are :math:`q_0` itself (the robot rests before the motion starts).
"""

from __future__ import annotations

from math import comb

MAX_ORDER = 3


def stencil(k: int) -> tuple[tuple[int, ...], tuple[float, ...]]:
    r"""Offsets and unit-dt coefficients of the k-th order difference.

    Args:
        k: derivative order, 0 <= k <= MAX_ORDER.

    Returns:
        (offsets, coefficients): offsets relative to t, and the coefficients
        :math:`\\sigma_i` so that :math:`D^{(k)} z_t = \\sum_i \\sigma_i z_{t+o_i} / \\Delta t^k`.
    """
    if not isinstance(k, int) or k < 0 or k > MAX_ORDER:
        raise ValueError(f"derivative order must be an integer in 0..{MAX_ORDER}; got {k!r}")
    start = -((k + 1) // 2)
    offsets = tuple(range(start, start + k + 1))
    coeffs = tuple(float((-1) ** (k - j) * comb(k, j)) for j in range(k + 1))
    return offsets, coeffs


def clique_window(orders) -> tuple[int, int]:
    """The (first, last) offsets of the clique that holds every order in ``orders``."""
    first, last = 0, 0
    for k in orders:
        offsets, _ = stencil(k)
        first, last = min(first, offsets[0]), max(last, offsets[-1])
    return first, last


def difference(z_at, t: int, k: int, dt: float):
    """The k-th finite difference at time t.

    Args:
        z_at: callable index -> task-space value (SX or array) at that time index.
        t: the time index.
        k: the derivative order.
        dt: the time step (> 0).
    """
    offsets, coeffs = stencil(k)
    scale = 1.0 / dt**k
    out = 0
    for o, c in zip(offsets, coeffs, strict=True):
        out = out + (c * scale) * z_at(t + o)
    return out
