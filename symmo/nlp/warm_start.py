"""Warm starts: a previous solution, its multipliers and its penalty, shifted for a receding horizon.

Replanning starts each solve from the last one. Its trajectory alone is not enough for an
augmented-Lagrangian solver: with the multipliers at zero and the penalty back at ``mu0``,
AL-Newton climbs the whole penalty ladder again (33 iterations a replan on the cylinder
grasp, about as many as from scratch). Started with the previous multipliers and penalty it
only corrects for what moved (see ``tests/test_replan.py``). :meth:`symmo.Result.warm_start`
makes a :class:`WarmStart`; every solver's ``run`` and :func:`symmo.solve` take one as
``x0`` (Ipopt uses its trajectory).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from symmo.errors import SpecError


@dataclass(frozen=True)
class WarmStart:
    """A start point: the trajectory x (n,) and, for AL-Newton, the multipliers and penalty.

    Attributes:
        x: the decision vector q_1 .. q_{T+1}, shape (n,).
        lam_g, lam_h: multipliers of the inequality and equality rows (None: start from zero).
        mu: the penalty weight to start from (None: the solver's ``mu0``).
    """

    x: np.ndarray
    lam_g: np.ndarray | None = None
    lam_h: np.ndarray | None = None
    mu: float | None = None

    def multipliers_for(self, m_g: int, m_h: int) -> tuple[np.ndarray, np.ndarray, float] | None:
        """(lam_g, lam_h, mu) checked against an NLP's row counts, or None without them.

        Raises:
            SpecError: multipliers of other sizes (a warm start from another structure), or a
                penalty that is not a finite number > 0.
        """
        if self.lam_g is None or self.lam_h is None or self.mu is None:
            return None
        lam_g, lam_h = np.asarray(self.lam_g, float).reshape(-1), np.asarray(self.lam_h, float).reshape(-1)
        if lam_g.size != m_g or lam_h.size != m_h:
            raise SpecError(
                f"the warm start's multipliers have {lam_g.size} + {lam_h.size} rows, the NLP {m_g} + {m_h}; "
                "warm-start from a result of the same problem structure."
            )
        if not (isinstance(self.mu, (int, float)) and math.isfinite(self.mu) and self.mu > 0):
            raise SpecError(f"the warm start's penalty mu must be a finite number > 0; got {self.mu!r}.")
        if not (np.all(np.isfinite(lam_g)) and np.all(np.isfinite(lam_h))):
            raise SpecError("the warm start's multipliers must be finite; they hold NaN or inf.")
        return lam_g, lam_h, float(self.mu)


def start_of(x0) -> tuple[object, WarmStart | None]:
    """The start trajectory of ``x0`` (None, an array, a :class:`WarmStart`, a Result) and its warm start."""
    if x0 is not None and hasattr(x0, "warm_start") and callable(x0.warm_start):  # a Result
        x0 = x0.warm_start()
    if isinstance(x0, WarmStart):
        return x0.x, x0
    return x0, None
