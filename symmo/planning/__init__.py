"""Motion generation on scenes: goals to configurations, seeds to motions, and the independent judge.

* :mod:`symmo.planning.judge`: the independent check of an executed motion (coal on the
  URDF's meshes at the 1 kHz samples, self-collision on the SRDF's pairs, limits, goal error);
* :mod:`symmo.planning.sampling`: OMPL RRT-Connect paths in joint space, shortcut and
  resampled into initial trajectories.
"""
