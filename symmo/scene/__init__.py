"""Scenes of obstacles, the robometrics problem format, and MotionBenchMaker-style problems.

* :mod:`symmo.scene.scene`: :class:`Scene`, a frozen collection of named, posed
  obstacles (box, cylinder, sphere, capsule, half-space), its JSON form and its
  :mod:`symmo.maps.geometry` shapes;
* :mod:`symmo.scene.robometrics`: :class:`BenchmarkProblem` and the robometrics /
  MotionBenchMaker YAML format (:func:`load_problems`, :func:`save_problems`);
* :mod:`symmo.scene.generate`: seeded Franka Panda problems in the eight
  MotionBenchMaker families (``from symmo.scene.generate import generate``; not
  re-exported here, where the name would hide the module).
"""

from symmo.scene.robometrics import BenchmarkProblem, load_problems, save_problems
from symmo.scene.scene import Obstacle, Scene, quaternion_from_matrix, rotation_matrix

__all__ = [
    "BenchmarkProblem",
    "Obstacle",
    "Scene",
    "load_problems",
    "quaternion_from_matrix",
    "rotation_matrix",
    "save_problems",
]
