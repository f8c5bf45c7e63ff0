"""The kinetic-energy experiment's trial problem as a spec file, for sweeps.

One structure per formulation ("exact", "cholesky", "traditional"; see
symmo/experiments/kinetic_energy.py): the start ``q0``, the palm target ``goal.target`` and the
energy term's weight ``energy.weight`` are parameters, so every trial of a formulation is an
instance of one compiled structure.
"""

from symmo.experiments.kinetic_energy import FORMULATIONS, TARGETS, reach_problem
from symmo.model.robot import load_robot

DESCRIPTION = "Kinetic-energy trial: reach a point, energy term labelled 'energy' (T=20, dt=0.1)"


def build(formulation: str = "exact", T: int = 20, dt: float = 0.1):
    """The trial problem of ``formulation`` (its energy term's weight 1, a parameter)."""
    rb = load_robot("apollo")
    energy = FORMULATIONS[formulation][0](rb, 1.0, label="energy")
    return reach_problem(rb, TARGETS[0], T, dt, energy=energy)
