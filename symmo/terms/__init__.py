"""Objective terms, one family per module; this package only re-exports."""

from symmo.terms.base import Term
from symmo.terms.derivatives import SquaredDerivative, acceleration, jerk, velocity
from symmo.terms.energy import CholeskyKineticEnergy, KineticEnergy, TraditionalKineticEnergy
from symmo.terms.general import FunctionTerm
from symmo.terms.potentials import JointLimitProximity, QuadraticPotential, UniformPotential, posture
from symmo.terms.torque import Torque

__all__ = [
    "CholeskyKineticEnergy",
    "FunctionTerm",
    "JointLimitProximity",
    "KineticEnergy",
    "QuadraticPotential",
    "SquaredDerivative",
    "Term",
    "Torque",
    "TraditionalKineticEnergy",
    "UniformPotential",
    "acceleration",
    "jerk",
    "posture",
    "velocity",
]
