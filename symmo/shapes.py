"""The shapes of obstacles and goals, by their public name: ``from symmo import shapes``.

``shapes.Sphere(center, radius)``, ``shapes.Box(center, half_extents)``, ``shapes.Cylinder``,
``shapes.Capsule``, ``shapes.Ellipsoid`` and ``shapes.HalfSpace`` are the classes of
:mod:`symmo.maps.geometry`, where each one's signed distance is defined (once); every field
may be a parameter. ``shapes.from_spec`` reads one from its JSON record.
"""

from symmo.maps.geometry import Box, Capsule, Cylinder, Ellipsoid, HalfSpace, Shape, Sphere
from symmo.maps.geometry import shape_from_spec as from_spec

__all__ = ["Box", "Capsule", "Cylinder", "Ellipsoid", "HalfSpace", "Shape", "Sphere", "from_spec"]
