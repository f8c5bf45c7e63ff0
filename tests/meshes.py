"""Small meshes the collision tests share."""

#: The 12 triangles of the unit cube [0, 1]^3, outward-facing.
CUBE_TRIANGLES = [
    ((0, 0, 0), (1, 1, 0), (1, 0, 0)),
    ((0, 0, 0), (0, 1, 0), (1, 1, 0)),
    ((0, 0, 1), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 1), (1, 1, 1), (0, 1, 1)),
    ((0, 0, 0), (1, 0, 0), (1, 0, 1)),
    ((0, 0, 0), (1, 0, 1), (0, 0, 1)),
    ((0, 1, 0), (1, 1, 1), (1, 1, 0)),
    ((0, 1, 0), (0, 1, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (0, 1, 1)),
    ((0, 0, 0), (0, 1, 1), (0, 1, 0)),
    ((1, 0, 0), (1, 1, 0), (1, 1, 1)),
    ((1, 0, 0), (1, 1, 1), (1, 0, 1)),
]

#: The sides of a flat box (metres): thin rims, where Lloyd-style refinement stops with
#: unequal bulges; the cube's triangles scaled by it make the plate mesh.
PLATE = (0.2, 0.16, 0.04)


def arm_urdf(name: str, body: str) -> str:
    """A robot ``name``: a base, revolute joint j1 (about z), and link "arm" with ``body`` inside it
    (its collision elements); ``body`` may close the arm link and add more after it."""
    return f"""<robot name="{name}">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="arm"/><axis xyz="0 0 1"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <link name="arm"><inertial><mass value="1"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/>
    </inertial>
{body}
</robot>"""
