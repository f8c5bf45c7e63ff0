"""The robot model: the URDF parsed by Pinocchio, rebuilt as CasADi SX.

* :mod:`symmo.model.robot`: :func:`load_robot` and the :class:`Robot` (frames, limits, task maps);
* :mod:`symmo.model.kinematics`: forward kinematics in SX, checked against Pinocchio;
* :mod:`symmo.model.inertia`: the Rigid Body Inertial Map and the mass matrix;
* :mod:`symmo.model.dynamics`: the RNEA in SX and the URDF's speed and effort limits;
* :mod:`symmo.model.collision`, :mod:`symmo.model.sphere_fit`, :mod:`symmo.model.sphere_search`:
  the collision spheres (the model, the cover and its measure, the search for centres);
* :mod:`symmo.model.descriptions`: robot sources, SRDF and locked joints;
* :mod:`symmo.model.robots`: the embedded URDFs.
"""
