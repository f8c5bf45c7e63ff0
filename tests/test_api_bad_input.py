"""Bad input at every public constructor and function is a SymmoError naming the argument.

Each case is one input that, before issue 11's audit, escaped as a plain TypeError,
ValueError, AttributeError, IndexError or CasADi RuntimeError, or was silently accepted.
The case asserts the SymmoError subclass and a fragment of the message that names the
argument (and, where it matters, what is allowed).
"""

from __future__ import annotations

import numpy as np
import pytest

import symmo
from symmo import constraints as C
from symmo import terms as Tm
from symmo.errors import ResultFileError, RobotModelError, SolverError, SpecError, SrdfError, SymmoError
from symmo.io.result_file import load_result_file
from symmo.io.spec import problem_from_dict
from symmo.maps import geometry as G
from symmo.maps import task_map as tm
from symmo.maps.workspace import workspace_geometry_map
from symmo.model.descriptions import MAX_LINKS, MAX_MOVING_JOINTS, MAX_URDF_BYTES
from symmo.model.robot import Robot
from symmo.problem import times
from symmo.solvers.al_options import ALNewtonOptions
from symmo.solvers.ipopt import IpoptOptions

R = symmo.load_robot("apollo")
Q0 = [0, 0.3, 0, 1.6, 0, 0.5, 0, 0.3]
PALM = R.position("palm")
Q = R.identity()
BALL = G.Sphere([0.5, 0, 0.5], 0.1)


def _problem(**kw):
    args = dict(robot=R, T=4, dt=0.1, q0=Q0, terms=[Tm.velocity(Q)], constraints=[C.JointLimits(R)])
    return symmo.Problem(**{**args, **kw})


PROBLEM = _problem()
RECORD = PROBLEM.to_dict()


def _record(path, value):
    """RECORD with the entry at ``path`` (keys and indices) replaced by ``value``."""
    import copy

    out = copy.deepcopy(RECORD)
    node = out
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return out


def _term(**entries):
    return _record(["terms", 0], {**RECORD["terms"][0], **entries})


CASES = [
    # --- load_robot ------------------------------------------------------------------------
    ("load_robot(3)", lambda: symmo.load_robot(3), RobotModelError, "got 3 (int)"),
    (
        "load_robot(locked=list)",
        lambda: symmo.load_robot("apollo", locked=["joint_1"]),
        RobotModelError,
        "locked",
    ),
    (
        "load_robot(locked=str)",
        lambda: symmo.load_robot("apollo", locked="joint_1"),
        RobotModelError,
        "locked",
    ),
    (
        "load_robot(locked value str)",
        lambda: symmo.load_robot("apollo", locked={"joint_1": "a"}),
        RobotModelError,
        'locked joint "joint_1"',
    ),
    (
        "load_robot(package_dirs=3)",
        lambda: symmo.load_robot("apollo", package_dirs=3),
        RobotModelError,
        "package_dirs",
    ),
    ("load_robot(srdf=3)", lambda: symmo.load_robot("apollo", srdf=3), SrdfError, "srdf must be"),
    ("from_urdf_string(None)", lambda: Robot.from_urdf_string(None), RobotModelError, "XML text"),
    # --- robot task maps -----------------------------------------------------------------------
    ("robot.point(offset=str)", lambda: R.point("palm", "abc"), SpecError, "point offset"),
    ("robot.com(3)", lambda: R.com(3), SpecError, "body must be"),
    ("robot.com([palm])", lambda: R.com(["palm"]), SpecError, "body must be"),
    ("robot.inertial_map(3)", lambda: R.inertial_map(3), SpecError, "bodies must be a list"),
    ("robot.inertial_map(str)", lambda: R.inertial_map("palm"), SpecError, "bodies must be a list of names"),
    ("robot.inertial_map([None])", lambda: R.inertial_map([None]), SpecError, "bodies must be a list"),
    ("robot.inertial_map([])", lambda: R.inertial_map([]), SpecError, "at least one body"),
    # --- task-map algebra -------------------------------------------------------------------
    ("map + str", lambda: PALM + "abc", SpecError, "Offset/scale for task map"),
    ("map * str", lambda: PALM * "abc", SpecError, "Offset/scale for task map"),
    ("map[5]", lambda: PALM[5], SpecError, "selected by integers"),
    ("map['a']", lambda: PALM["a"], SpecError, "selected by integers"),
    ("map[1.5]", lambda: PALM[1.5], SpecError, "selected by integers"),
    ("list(map)", lambda: tm.stack(PALM), SpecError, "takes a list of task maps"),
    ("stack([1, 2])", lambda: tm.stack([1, 2]), SpecError, "stack() (map 0) needs a TaskMap"),
    ("weighted_average(weights=str)", lambda: tm.weighted_average([PALM, PALM], "ab"), SpecError, "weights"),
    ("weighted_average([1, 2])", lambda: tm.weighted_average([1, 2], [1, 1]), SpecError, "needs a TaskMap"),
    ("TaskMap(spec=None)", lambda: tm.TaskMap(R.q, R.q, None), SpecError, "spec must be a dict"),
    ("TaskMap(expr=str)", lambda: tm.TaskMap(R.q, "abc", {}), SpecError, "expr must be a CasADi SX"),
    ("workspace(position=None)", lambda: workspace_geometry_map(None, [BALL]), SpecError, "needs a TaskMap"),
    (
        "workspace(obstacles=shape)",
        lambda: workspace_geometry_map(PALM, BALL),
        SpecError,
        "a list of obstacle",
    ),
    (
        "workspace(strength=str)",
        lambda: workspace_geometry_map(PALM, [BALL], "a"),
        SpecError,
        "strength must be",
    ),
    (
        "workspace(strength=True)",
        lambda: workspace_geometry_map(PALM, [BALL], True),
        SpecError,
        "strength must be",
    ),
    # --- shapes ------------------------------------------------------------------------------------
    ("Sphere(center=str)", lambda: G.Sphere("abc", 0.1), SpecError, "sphere center must be 3"),
    ("Sphere(center=dict)", lambda: G.Sphere({"x": 1}, 0.1), SpecError, "sphere center must be 3"),
    (
        "Sphere(radius=None)",
        lambda: G.Sphere([0, 0, 0], None),
        SpecError,
        "sphere radius must be a number > 0",
    ),
    ("Sphere(radius=str)", lambda: G.Sphere([0, 0, 0], "a"), SpecError, "sphere radius must be a number"),
    ("Sphere(radius=True)", lambda: G.Sphere([0, 0, 0], True), SpecError, "sphere radius must be a number"),
    ("Capsule(a=str)", lambda: G.Capsule("abc", [0, 0, 1], 0.1), SpecError, "capsule end a"),
    ("Capsule(radius=list)", lambda: G.Capsule([0, 0, 0], [0, 0, 1], []), SpecError, "capsule radius"),
    ("Cylinder(axis=str)", lambda: G.Cylinder([0, 0, 0], "abc", 0.1), SpecError, "cylinder axis"),
    (
        "Cylinder(length=str)",
        lambda: G.Cylinder([0, 0, 0], [0, 0, 1], 0.1, "a"),
        SpecError,
        "cylinder length",
    ),
    (
        "Cylinder(length=True)",
        lambda: G.Cylinder([0, 0, 0], [0, 0, 1], 0.1, True),
        SpecError,
        "cylinder length",
    ),
    ("Box(half_extents=str)", lambda: G.Box([0, 0, 0], "abc"), SpecError, "box half_extents"),
    ("Box(rotation=str)", lambda: G.Box([0, 0, 0], [1, 1, 1], "abc"), SpecError, "box rotation"),
    (
        "Box(rotation=reflection)",
        lambda: G.Box([0, 0, 0], [1, 1, 1], -np.eye(3)),
        SpecError,
        "determinant +1",
    ),
    ("Ellipsoid(radii=str)", lambda: G.Ellipsoid([0, 0, 0], "abc"), SpecError, "ellipsoid radii"),
    ("HalfSpace(normal=str)", lambda: G.HalfSpace("abc", 0.0), SpecError, "half-space normal"),
    ("HalfSpace(offset=None)", lambda: G.HalfSpace([0, 0, 1], None), SpecError, "half-space offset"),
    (
        "HalfSpace(offset=nan)",
        lambda: G.HalfSpace([0, 0, 1], np.nan),
        SpecError,
        "half-space offset must be finite",
    ),
    (
        "HalfSpace(offset=inf)",
        lambda: G.HalfSpace([0, 0, 1], np.inf),
        SpecError,
        "half-space offset must be finite",
    ),
    ("shape_from_spec(None)", lambda: G.shape_from_spec(None), SpecError, "a shape spec must be a dict"),
    ("shape_from_spec(str)", lambda: G.shape_from_spec("sphere"), SpecError, "a shape spec must be a dict"),
    ("shape_from_spec(kind=[])", lambda: G.shape_from_spec({"kind": []}), SpecError, "unknown shape kind"),
    (
        "shape_from_spec(missing radius)",
        lambda: G.shape_from_spec({"kind": "sphere", "center": [0, 0, 0]}),
        SpecError,
        "missing ['radius']",
    ),
    (
        "shape_from_spec(unknown field)",
        lambda: G.shape_from_spec({"kind": "sphere", "center": [0, 0, 0], "radius": 1, "foo": 1}),
        SpecError,
        "unknown ['foo']",
    ),
    # --- times ---------------------------------------------------------------------------------
    ("times.parse([])", lambda: times.parse([]), SpecError, "nonempty list of integer steps"),
    # --- terms ---------------------------------------------------------------------------------
    (
        "SquaredDerivative(weight=True)",
        lambda: Tm.SquaredDerivative(Q, (1,), True),
        SpecError,
        "weight must be",
    ),
    ("SquaredDerivative(orders=None)", lambda: Tm.SquaredDerivative(Q, None), SpecError, "derivative orders"),
    ("SquaredDerivative(orders=1.5)", lambda: Tm.SquaredDerivative(Q, 1.5), SpecError, "derivative orders"),
    (
        "SquaredDerivative(orders=(True,))",
        lambda: Tm.SquaredDerivative(Q, (True,)),
        SpecError,
        "derivative orders",
    ),
    (
        "SquaredDerivative(order_weights=str)",
        lambda: Tm.SquaredDerivative(Q, (1,), order_weights="abc"),
        SpecError,
        "order_weights must be 1",
    ),
    (
        "SquaredDerivative(target=str)",
        lambda: Tm.SquaredDerivative(Q, (1,), target="abc"),
        SpecError,
        "target",
    ),
    (
        "SquaredDerivative(target=dict)",
        lambda: Tm.SquaredDerivative(Q, (1,), target={"a": 1}),
        SpecError,
        "target",
    ),
    (
        "SquaredDerivative(label=3)",
        lambda: Tm.SquaredDerivative(Q, (1,), label=3),
        SpecError,
        "label must be",
    ),
    (
        "SquaredDerivative(label=[])",
        lambda: Tm.SquaredDerivative(Q, (1,), label=["a"]),
        SpecError,
        "label must be",
    ),
    (
        "SquaredDerivative(integrate='no')",
        lambda: Tm.SquaredDerivative(Q, (1,), integrate="no"),
        SpecError,
        "integrate must be True or False",
    ),
    ("velocity(None)", lambda: Tm.velocity(None), SpecError, "terms.velocity needs a TaskMap"),
    ("velocity('palm')", lambda: Tm.velocity("palm"), SpecError, "robot.position('palm')"),
    ("acceleration(3)", lambda: Tm.acceleration(3), SpecError, "terms.acceleration needs a TaskMap"),
    ("jerk(robot)", lambda: Tm.jerk(R), SpecError, "terms.jerk needs a TaskMap"),
    (
        "QuadraticPotential(None, ...)",
        lambda: Tm.QuadraticPotential(None, [0, 0, 0]),
        SpecError,
        "needs a TaskMap",
    ),
    (
        "QuadraticPotential(target=str)",
        lambda: Tm.QuadraticPotential(PALM, "abc"),
        SpecError,
        "target must be 3",
    ),
    (
        "QuadraticPotential(component_weights=str)",
        lambda: Tm.QuadraticPotential(PALM, [0, 0, 0], component_weights="abc"),
        SpecError,
        "component_weights must be 3",
    ),
    (
        "UniformPotential(None, ...)",
        lambda: Tm.UniformPotential(None, [0, 0, 1]),
        SpecError,
        "needs a TaskMap",
    ),
    (
        "UniformPotential(direction=str)",
        lambda: Tm.UniformPotential(PALM, "abc"),
        SpecError,
        "direction must be 3",
    ),
    ("posture(robot=None)", lambda: Tm.posture(None, Q0), SpecError, "posture needs a symmo Robot"),
    ("posture(default=str)", lambda: Tm.posture(R, "abc"), SpecError, "target must be 8"),
    (
        "JointLimitProximity(robot=None)",
        lambda: Tm.JointLimitProximity(None),
        SpecError,
        "needs a symmo Robot",
    ),
    ("JointLimitProximity(robot=map)", lambda: Tm.JointLimitProximity(PALM), SpecError, "got TaskMap"),
    (
        "JointLimitProximity(margin=None)",
        lambda: Tm.JointLimitProximity(R, None),
        SpecError,
        "margin must be a number",
    ),
    (
        "JointLimitProximity(margin=str)",
        lambda: Tm.JointLimitProximity(R, "a"),
        SpecError,
        "margin must be a number",
    ),
    (
        "JointLimitProximity(margin=[])",
        lambda: Tm.JointLimitProximity(R, []),
        SpecError,
        "margin must be a number",
    ),
    (
        "JointLimitProximity(margin=True)",
        lambda: Tm.JointLimitProximity(R, True),
        SpecError,
        "margin must be",
    ),
    (
        "KineticEnergy(robot=str)",
        lambda: Tm.KineticEnergy("apollo"),
        SpecError,
        "KineticEnergy needs a symmo Robot",
    ),
    (
        "KineticEnergy(bodies=str)",
        lambda: Tm.KineticEnergy(R, bodies="palm"),
        SpecError,
        "bodies must be a list",
    ),
    ("KineticEnergy(bodies=[])", lambda: Tm.KineticEnergy(R, bodies=[]), SpecError, "at least one body"),
    ("KineticEnergy(weight=True)", lambda: Tm.KineticEnergy(R, True), SpecError, "weight must be a number"),
    (
        "TraditionalKineticEnergy(robot=None)",
        lambda: Tm.TraditionalKineticEnergy(None),
        SpecError,
        "TraditionalKineticEnergy needs a symmo Robot",
    ),
    (
        "CholeskyKineticEnergy(robot=3)",
        lambda: Tm.CholeskyKineticEnergy(3),
        SpecError,
        "CholeskyKineticEnergy needs a symmo Robot",
    ),
    (
        "Torque(weights_per_joint=str)",
        lambda: Tm.Torque(R, weights_per_joint="a"),
        SpecError,
        "weights_per_joint",
    ),
    ("Torque(weight=True)", lambda: Tm.Torque(R, True), SpecError, "weight must be a number"),
    (
        "FunctionTerm(label=3)",
        lambda: Tm.FunctionTerm(PALM, (1,), lambda y: y[0], label=3),
        SpecError,
        "label",
    ),
    # --- constraints ---------------------------------------------------------------------------
    ("JointLimits(robot=None)", lambda: C.JointLimits(None), SpecError, "JointLimits needs a symmo Robot"),
    ("JointLimits(label=3)", lambda: C.JointLimits(R, label=3), SpecError, "label must be a nonempty string"),
    (
        "JointLimits(label=[])",
        lambda: C.JointLimits(R, label=[]),
        SpecError,
        "label must be a nonempty string",
    ),
    ("ObstacleAvoidance(robot=str)", lambda: C.ObstacleAvoidance("a", BALL, {"palm": 0}), SpecError, "Robot"),
    (
        "ObstacleAvoidance(margins=str)",
        lambda: C.ObstacleAvoidance(R, BALL, "palm"),
        SpecError,
        "margins must be",
    ),
    ("ObstacleAvoidance(margins=list)", lambda: C.ObstacleAvoidance(R, BALL, ["palm"]), SpecError, "margins"),
    (
        "ObstacleAvoidance(frame 3)",
        lambda: C.ObstacleAvoidance(R, BALL, {3: 0.0}),
        SpecError,
        "frames of margins",
    ),
    (
        "PointGoal(task_map=None)",
        lambda: C.PointGoal(None, [0.3, 0, 0.5]),
        SpecError,
        "PointGoal) needs a TaskMap",
    ),
    ("PointGoal(task_map=robot)", lambda: C.PointGoal(R, [0.3, 0, 0.5]), SpecError, "got Robot"),
    ("PointGoal(target=str)", lambda: C.PointGoal(PALM, "abc"), SpecError, "target must be 3"),
    ("PointGoal(robot=str)", lambda: C.PointGoal(PALM, [0.3, 0, 0.5], robot="a"), SpecError, "symmo Robot"),
    ("PointGoal(label=3)", lambda: C.PointGoal(PALM, [0.3, 0, 0.5], label=3), SpecError, "label must be"),
    ("SetGoal(task_map=str)", lambda: C.SetGoal("palm", BALL), SpecError, "needs a TaskMap"),
    ("SurfaceContact(robot=None)", lambda: C.SurfaceContact(None, ["palm"], BALL), SpecError, "symmo Robot"),
    (
        "SurfaceContact(frames=None)",
        lambda: C.SurfaceContact(R, None, BALL),
        SpecError,
        "frames must be a list",
    ),
    ("SurfaceContact(frames=3)", lambda: C.SurfaceContact(R, 3, BALL), SpecError, "frames must be a list"),
    ("SurfaceContact(frames='palm')", lambda: C.SurfaceContact(R, "palm", BALL), SpecError, "write ['palm']"),
    (
        "SurfaceContact(offset=True)",
        lambda: C.SurfaceContact(R, ["palm"], BALL, offset=True),
        SpecError,
        "offset",
    ),
    (
        "AxisAlignment(robot=None)",
        lambda: C.AxisAlignment(None, "palm", 2, [0, 0, 1]),
        SpecError,
        "symmo Robot",
    ),
    (
        "AxisAlignment(direction=str)",
        lambda: C.AxisAlignment(R, "palm", 2, "abc"),
        SpecError,
        "direction must be 3",
    ),
    ("TorqueLimits(robot=map)", lambda: C.TorqueLimits(PALM), SpecError, "TorqueLimits needs a symmo Robot"),
    (
        "VelocityLimits(robot=None)",
        lambda: C.VelocityLimits(None),
        SpecError,
        "VelocityLimits needs a symmo Robot",
    ),
    ("VelocityLimits(scale=True)", lambda: C.VelocityLimits(R, True), SpecError, "scale must be a number"),
    # --- Problem ---------------------------------------------------------------------------------
    ("Problem(name=3)", lambda: _problem(name=3), SpecError, "Problem name must be"),
    ("Problem(name=None)", lambda: _problem(name=None), SpecError, "Problem name must be"),
    ("Problem(description=3)", lambda: _problem(description=3), SpecError, "description must be a string"),
    ("Problem(dt='0.1')", lambda: _problem(dt="0.1"), SpecError, "dt must be a number"),
    (
        "Problem(parameter_aliases=None)",
        lambda: _problem(parameter_aliases=None),
        SpecError,
        "parameter_aliases",
    ),
    (
        "Problem(parameter_aliases=str)",
        lambda: _problem(parameter_aliases="a"),
        SpecError,
        "parameter_aliases",
    ),
    (
        "Problem(parameter_aliases={a: 3})",
        lambda: _problem(parameter_aliases={"a": 3}),
        SpecError,
        "parameter alias 'a': its labels",
    ),
    (
        "Problem(a term on another robot)",
        lambda: _problem(terms=[Tm.velocity(symmo.load_robot("apollo").identity())]),
        SpecError,
        "built on another robot",
    ),
    (
        "build(cache_dir=3)",
        lambda: PROBLEM.build(cache_dir=3),
        SpecError,
        "cache_dir must be the path of a folder",
    ),
    ("build(cache_dir=a file)", lambda: PROBLEM.build(cache_dir=__file__), SpecError, "cache_dir must be"),
    # --- solve and solver options ----------------------------------------------------------------
    (
        "solve(solver=None)",
        lambda: symmo.solve(PROBLEM.build("reference"), None),
        SpecError,
        'Unknown solver "None"',
    ),
    ("solve(solver=3)", lambda: symmo.solve(PROBLEM.build("reference"), 3), SpecError, 'Unknown solver "3"'),
    (
        "ALNewtonOptions(mu_increase=None)",
        lambda: ALNewtonOptions(mu_increase=None),
        SolverError,
        "mu_increase",
    ),
    (
        "ALNewtonOptions(mu_increase='a')",
        lambda: ALNewtonOptions(mu_increase="a"),
        SolverError,
        "mu_increase",
    ),
    (
        "ALNewtonOptions(violation_decrease=None)",
        lambda: ALNewtonOptions(violation_decrease=None),
        SolverError,
        "violation_decrease must be a number in [0, 1]",
    ),
    (
        "ALNewtonOptions(damping_increase=[])",
        lambda: ALNewtonOptions(damping_increase=[]),
        SolverError,
        "damping_i",
    ),
    (
        "ALNewtonOptions(damping_decrease='a')",
        lambda: ALNewtonOptions(damping_decrease="a"),
        SolverError,
        "(0, 1]",
    ),
    (
        "ALNewtonOptions(damping_decrease_fast=None)",
        lambda: ALNewtonOptions(damping_decrease_fast=None),
        SolverError,
        "damping_decrease_fast",
    ),
    (
        "ALNewtonOptions(fast_decrease_gain='a')",
        lambda: ALNewtonOptions(fast_decrease_gain="a"),
        SolverError,
        "fast_decrease_gain",
    ),
    ("ALNewtonOptions(armijo_c1=None)", lambda: ALNewtonOptions(armijo_c1=None), SolverError, "armijo_c1"),
    (
        "ALNewtonOptions(backtracking_factor='a')",
        lambda: ALNewtonOptions(backtracking_factor="a"),
        SolverError,
        "backtracking_factor must be a number in (0, 1)",
    ),
    (
        "ALNewtonOptions(damping_min=-1)",
        lambda: ALNewtonOptions(damping_min=-1.0),
        SolverError,
        "damping_min",
    ),
    (
        "ALNewtonOptions(damping_min=nan)",
        lambda: ALNewtonOptions(damping_min=np.nan),
        SolverError,
        "damping_min",
    ),
    (
        "IpoptOptions(tol=None)",
        lambda: IpoptOptions(tol=None),
        SolverError,
        "IpoptOptions.tol must be a number",
    ),
    (
        "IpoptOptions(tol=inf)",
        lambda: IpoptOptions(tol=np.inf),
        SolverError,
        "IpoptOptions.tol must be finite",
    ),
    ("IpoptOptions(tol=True)", lambda: IpoptOptions(tol=True), SolverError, "IpoptOptions.tol"),
    (
        "IpoptOptions(constr_viol_tol='a')",
        lambda: IpoptOptions(constr_viol_tol="a"),
        SolverError,
        "constr_viol_tol",
    ),
    (
        "IpoptOptions(max_iter=None)",
        lambda: IpoptOptions(max_iter=None),
        SolverError,
        "max_iter must be an integer",
    ),
    (
        "IpoptOptions(max_iter='a')",
        lambda: IpoptOptions(max_iter="a"),
        SolverError,
        "max_iter must be an integer",
    ),
    (
        "IpoptOptions(max_iter=nan)",
        lambda: IpoptOptions(max_iter=np.nan),
        SolverError,
        "max_iter must be an integer",
    ),
    (
        "IpoptOptions(max_iter=1.5)",
        lambda: IpoptOptions(max_iter=1.5),
        SolverError,
        "max_iter must be an integer",
    ),
    (
        "IpoptOptions(time_limit='a')",
        lambda: IpoptOptions(time_limit="a"),
        SolverError,
        "time_limit",
    ),
    (
        "IpoptOptions(print_level=13)",
        lambda: IpoptOptions(print_level=13),
        SolverError,
        "print_level must be an",
    ),
    ("IpoptOptions(print_level=-1)", lambda: IpoptOptions(print_level=-1), SolverError, "print_level"),
    ("IpoptOptions(print_level='a')", lambda: IpoptOptions(print_level="a"), SolverError, "print_level"),
    (
        "IpoptOptions(extra=None)",
        lambda: IpoptOptions(extra=None),
        SolverError,
        "IpoptOptions.extra must be a dict",
    ),
    (
        "IpoptOptions(extra=list)",
        lambda: IpoptOptions(extra=[1]),
        SolverError,
        "IpoptOptions.extra must be a dict",
    ),
    ("IpoptOptions(extra={3: 1})", lambda: IpoptOptions(extra={3: 1}), SolverError, "option name"),
    (
        "IpoptOptions(extra unknown option)",
        lambda: IpoptOptions(extra={"no_such_option": 1}),
        SolverError,
        "No such IPOPT option: no_such_option",
    ),
    (
        "IpoptOptions(extra bad value)",
        lambda: IpoptOptions(extra={"mu_strategy": "nope"}),
        SolverError,
        "not a valid setting for Option: mu_strategy",
    ),
    (
        "IpoptOptions(extra bad type)",
        lambda: IpoptOptions(extra={"mu_strategy": 3}),
        SolverError,
        "takes a string",
    ),
    (
        "solve(ipopt, extra unknown option)",
        lambda: symmo.solve(PROBLEM.build("reference"), "ipopt-exact", {"extra": {"nope": 1}}),
        SolverError,
        "No such IPOPT option: nope",
    ),
    # --- problem records --------------------------------------------------------------------------
    (
        "problem_from_dict(robot=None)",
        lambda: problem_from_dict(RECORD, None),
        SpecError,
        "problem_from_dict needs",
    ),
    (
        "problem_from_dict(no robot)",
        lambda: problem_from_dict(_record(["robot"], None), R),
        SpecError,
        "'robot'",
    ),
    (
        "problem_from_dict(robot=str)",
        lambda: problem_from_dict(_record(["robot"], "apollo"), R),
        SpecError,
        "'robot'",
    ),
    (
        "problem_from_dict(terms=None)",
        lambda: problem_from_dict(_record(["terms"], None), R),
        SpecError,
        "'terms'",
    ),
    (
        "problem_from_dict(a term = str)",
        lambda: problem_from_dict(_record(["terms", 0], "abc"), R),
        SpecError,
        "a term record must be a dict",
    ),
    (
        "problem_from_dict(a constraint = None)",
        lambda: problem_from_dict(_record(["constraints", 0], None), R),
        SpecError,
        "a constraint record must be a dict",
    ),
    (
        "problem_from_dict(sum of one map)",
        lambda: problem_from_dict(_term(map={"map": "sum", "of": [{"map": "identity"}]}), R),
        SpecError,
        "terms[0] has a missing or bad entry (IndexError",
    ),
    (
        "problem_from_dict(select 'a')",
        lambda: problem_from_dict(_term(map={"map": "select", "indices": "a", "of": {"map": "identity"}}), R),
        SpecError,
        "selected by integers",
    ),
    (
        "problem_from_dict(select 99)",
        lambda: problem_from_dict(
            _term(map={"map": "select", "indices": [99], "of": {"map": "identity"}}), R
        ),
        SpecError,
        "selected by integers",
    ),
    (
        "problem_from_dict(custom garbage)",
        lambda: problem_from_dict(_term(map={"map": "custom", "casadi": "garbage"}), R),
        SpecError,
        "terms[0] has a missing or bad entry (RuntimeError",
    ),
    (
        "problem_from_dict(offset 'a')",
        lambda: problem_from_dict(_term(map={"map": "offset", "offset": "a", "of": {"map": "identity"}}), R),
        SpecError,
        "Offset/scale for task map",
    ),
    (
        "problem_from_dict(target 'abc')",
        lambda: problem_from_dict(_term(target="abc"), R),
        SpecError,
        "target",
    ),
    (
        "problem_from_dict(integrate 'no')",
        lambda: problem_from_dict(_term(integrate="no"), R),
        SpecError,
        "integrate",
    ),
    (
        "problem_from_dict(name 3)",
        lambda: problem_from_dict(_record(["name"], 3), R),
        SpecError,
        "Problem name",
    ),
    (
        "problem_from_dict(aliases str)",
        lambda: problem_from_dict(_record(["parameter_aliases"], "a"), R),
        SpecError,
        "parameter_aliases must be a dict",
    ),
    (
        "problem_from_dict(parameters list)",
        lambda: problem_from_dict(_record(["parameters"], [1, 2]), R),
        SpecError,
        "the record's parameters must be a dict",
    ),
    # --- result files -----------------------------------------------------------------------------
    ("load_result_file(None)", lambda: load_result_file(None), ResultFileError, "takes the path of a .npz"),
    ("load_result_file(3)", lambda: load_result_file(3), ResultFileError, "takes the path of a .npz"),
]


@pytest.mark.parametrize(("call", "error", "fragment"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input_is_a_symmo_error_naming_the_argument(call, error, fragment):
    with pytest.raises(error) as caught:
        call()
    assert isinstance(caught.value, SymmoError)
    assert fragment in str(caught.value)


def test_a_self_referencing_map_record_is_a_spec_error():
    scale = {"map": "scale", "factor": 1.0}
    scale["of"] = scale
    with pytest.raises(SpecError, match=r"terms\[0\] has a missing or bad entry \(RecursionError"):
        problem_from_dict(_term(map=scale), R)


def test_every_malformed_term_entry_is_a_spec_error():
    """Each entry of a recorded term replaced by None or a string: a SymmoError or the same problem."""
    for key in RECORD["terms"][0]:
        for value in (None, "abc", [], {}):
            try:
                problem_from_dict(_term(**{key: value}), R)
            except SymmoError:
                pass


# --- robot size at load ---------------------------------------------------------------------------
def _chain_urdf(links: int, moving: bool = True) -> str:
    """A serial chain of ``links`` links joined by revolute (or fixed) joints."""
    parts = ['<robot name="chain">', '<link name="l0"/>']
    for i in range(1, links):
        parts.append(f'<link name="l{i}"/>')
        kind = "revolute" if moving else "fixed"
        limit = '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/>' if moving else ""
        parts.append(
            f'<joint name="j{i}" type="{kind}"><parent link="l{i - 1}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 0.01"/>{limit}</joint>'
        )
    return "\n".join([*parts, "</robot>"])


def test_robots_within_the_bounds_load():
    robot = Robot.from_urdf_string(_chain_urdf(60))
    assert robot.nq == 59  # a humanoid's size loads


def test_too_many_moving_joints_are_refused_before_pinocchio(tmp_path, monkeypatch):
    import pinocchio as pin

    built = []
    monkeypatch.setattr(pin, "buildModelFromXML", lambda text: built.append(text))
    path = tmp_path / "long.urdf"
    path.write_text(_chain_urdf(MAX_MOVING_JOINTS + 2))
    with pytest.raises(RobotModelError) as caught:
        symmo.load_robot(path)
    message = str(caught.value)
    assert (
        f"has {MAX_MOVING_JOINTS + 1} moving joints" in message and f"at most {MAX_MOVING_JOINTS}" in message
    )
    assert "locked=" in message and not built  # the fix, and Pinocchio never saw it


def test_ten_thousand_links_are_refused():
    with pytest.raises(
        RobotModelError, match=rf"has 10000 links, more than symmo loads \(at most {MAX_LINKS}\)"
    ):
        Robot.from_urdf_string(_chain_urdf(10_000, moving=False))


def test_a_huge_urdf_file_is_refused_before_reading(tmp_path):
    path = tmp_path / "huge.urdf"
    with open(path, "wb") as stream:
        stream.truncate(MAX_URDF_BYTES + 1)  # sparse: no disk used
    with pytest.raises(RobotModelError, match=rf"has {MAX_URDF_BYTES + 1} bytes.*at most {MAX_URDF_BYTES}"):
        symmo.load_robot(path)
