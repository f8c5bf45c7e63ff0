"""Where each group's per-step pieces go in the whole trajectory.

Every group of :mod:`symmo.evaluators.cliques` gets its rows' places in g and h
(:func:`row_layout`, problem order), the flat indices that gather its clique inputs from
Q = [q_0; x], and the targets of its gradient and lower-band Hessian entries
(:func:`clique_indices`); entries on the fixed prefix q_0 are discarded.
"""

from __future__ import annotations

import numpy as np

from symmo.errors import SpecError
from symmo.evaluators.cliques import CliqueGroup


def row_layout(problem, groups: list[CliqueGroup], row_counts: dict) -> tuple[int, int, list, list]:
    """Give each group its g and h row indices in problem order; returns (m_g, m_h, g_labels, h_labels).

    Args:
        problem: the problem.
        groups: the groups (``g_index``, ``h_index``, ``m_g``, ``m_h`` set here).
        row_counts: constraint position -> [(sense, rows per step), ...] (main rows, side rows).
    """
    T = problem.T
    owner = {k: grp for grp in groups for k in grp.constraints}
    rows_of: dict = {id(grp): {"g": {}, "h": {}} for grp in groups}
    g_labels, h_labels = [], []
    g_pos = h_pos = 0
    for k, con in enumerate(problem.constraints):
        steps = con.times.resolve(T)
        if not steps:
            continue
        grp = owner[k]
        for s, t in enumerate(steps):
            for part, (sense, m) in enumerate(row_counts[k]):
                if sense == "ineq":
                    rows_of[id(grp)]["g"].setdefault(s, []).extend(range(g_pos, g_pos + m))
                    g_pos += m
                    names = (
                        con.row_names(t, m)
                        if part == 0
                        else [f"{con.label} side[{i}] t={t}" for i in range(m)]
                    )
                    g_labels += names
                else:
                    rows_of[id(grp)]["h"].setdefault(s, []).extend(range(h_pos, h_pos + m))
                    h_pos += m
                    h_labels += con.row_names(t, m)
    for grp in groups:
        S = len(grp.steps)
        for which in ("g", "h"):
            rows = rows_of[id(grp)][which]
            flat = [i for s in range(S) for i in rows.get(s, [])]
            setattr(grp, f"{which}_index", np.asarray(flat, dtype=np.int64))
            setattr(grp, f"m_{which}", len(flat) // S)
    return g_pos, h_pos, g_labels, h_labels


def row_steps(groups: list[CliqueGroup], m_g: int, m_h: int) -> tuple[np.ndarray, np.ndarray]:
    """The step t of every row of g and of h (shapes (m_g,), (m_h,)), from the groups' row indices."""
    out = {"g": np.zeros(m_g, dtype=np.int64), "h": np.zeros(m_h, dtype=np.int64)}
    for grp in groups:
        for which in ("g", "h"):
            index = getattr(grp, f"{which}_index")
            if index is not None and len(index):
                out[which][index] = np.repeat(np.asarray(grp.steps), getattr(grp, f"m_{which}"))
    return out["g"], out["h"]


def clique_indices(grp: CliqueGroup, d: int, n: int, bandwidth: int) -> None:
    """Gather indices of the clique input and scatter targets of its gradient and Hessian."""
    W = grp.width
    wd = W * d
    times = grp.steps[:, None] + grp.first + np.arange(W)[None, :]  # (S, W)
    comp = np.arange(d)
    grp.gather = (np.maximum(times, 0)[:, :, None] * d + comp).reshape(-1)
    pos, ok = decision_positions(grp, d)
    grp.grad_target = np.where(ok, pos, n).reshape(-1)
    rows, cols = tril_entries(wd)
    gi, gj = pos[:, rows], pos[:, cols]  # (S, nnz)
    both = ok[:, rows] & ok[:, cols]
    if np.any((gi - gj)[both] > bandwidth) or np.any((gi - gj)[both] < 0):
        raise SpecError(
            f"a clique of {W} configurations does not fit the Hessian's half-bandwidth {bandwidth}; "
            "declare block_bandwidth from the widest clique of terms and constraints."
        )
    size = (bandwidth + 1) * n
    grp.hess_target = np.where(both, (gi - gj) * n + gj, size).reshape(-1)


def decision_positions(grp: CliqueGroup, d: int) -> tuple[np.ndarray, np.ndarray]:
    """(pos, free), shape (S, W d): each clique entry's decision index, and whether it is free (t >= 1)."""
    W, S = grp.width, len(grp.steps)
    times = grp.steps[:, None] + grp.first + np.arange(W)[None, :]
    pos = ((times - 1)[:, :, None] * d + np.arange(d)).reshape(S, W * d)
    return pos, np.repeat(times >= 1, d, axis=1)


def tril_entries(wd: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the lower triangle of a (wd, wd) matrix in CasADi's column-major order."""
    rows, cols = [], []
    for col in range(wd):
        rows.extend(range(col, wd))
        cols.extend([col] * (wd - col))
    return np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
