"""The MJCF (MuJoCo model) of the robot and an arena, generated from the robot description.

The same links, joints, limits, masses and inertias as the URDF (:mod:`oal_description.urdf`:
``link_k`` the child of ``joint_k``, the root ``link_0`` at the head link's midpoint, each link
a uniform box of its length x width x width for mass and inertia), set up as the dynamic
engine of issue 22 (docs/mujoco.md says why each setting, with its source and units):

- a planar root (slide x, slide y, hinge z): the body moves in the plane only;
- collision shapes: a capsule of radius width/2 along each link (against posts and walls, both
  frictionless, condim 1) and a row of small spheres under each link (against the ground,
  elliptic cone, Coulomb mu), each sphere sunk by ``ground_depth_m`` so that it carries its
  share of the weight (the engine, oal_sim.mujoco_world, calibrates the depths);
- yaw joints driven by AX-12A position servos: gain = torque limit / compliance slope, force
  limit = stall torque x supply / rated voltage x register 34 / 1023, joint damping = the DC
  motor's torque-speed line (stall torque / no-load speed); pitch joints held (welded) unless
  ``pitch_joints`` (kinematics only: hinges about y, no actuator).

This module writes XML text only (no MuJoCo import): the engine compiles it.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from oal_description.arena import Arena
from oal_description.robot import Joint, Robot
from oal_description.urdf import AXIS_XYZ, _box_inertia, _num, _xyz, link_boxes

#: collision bit of the link capsules and obstacles (the ground spheres meet the ground in explicit pairs)
OBSTACLE_BIT = 2
#: MuJoCo's smallest constraint impedance (mjMINIMP): the softest normal, see docs/mujoco.md
D_MIN = 1e-4


class MjcfError(ValueError):
    """Options the model cannot be built with (the message says what is allowed)."""


@dataclass(frozen=True)
class MjcfOptions:
    """Settings of the generated model (SI units); defaults are the tuned engine's (docs/mujoco.md)."""

    timestep_s: float = 1e-3
    spheres_per_link: int = 3  # ground contact spheres per URDF link, at the midpoints of equal parts
    sphere_radius_m: float = 0.004
    noslip_iterations: int = 5
    solver_iterations: int = 20
    #: normal stiffness of the direct ground solref (1/s^2); with solimp d = D_MIN the depths are
    #: a fraction of a millimetre (the engine calibrates them to the weight)
    ground_stiffness: float = 3000.0
    #: damping b (1/s) of the direct solreffriction: the main solve's friction is a soft drag of
    #: about b v / A per contact (A MuJoCo's inverse-weight estimate) that noslip then makes exact;
    #: larger b inflates the elliptic cone's normal force of a sliding contact (docs/mujoco.md)
    friction_damping: float = 0.3
    obstacle_timeconst_s: float = 0.002  # solref of post and wall contacts (standard form, damping ratio 1)
    wall_thickness_m: float = 0.01
    pitch_joints: bool = False  # True: hinges about y for the pitch joints (kinematic checks)

    def check(self) -> None:
        positive = {
            k: getattr(self, k)
            for k in (
                "timestep_s",
                "sphere_radius_m",
                "ground_stiffness",
                "obstacle_timeconst_s",
                "wall_thickness_m",
                "friction_damping",
            )
        }
        for key, v in positive.items():
            if not (math.isfinite(v) and v > 0):
                raise MjcfError(f"mjcf option {key} must be a finite number > 0, got {v}")
        if self.spheres_per_link < 1:
            raise MjcfError(f"mjcf option spheres_per_link must be >= 1, got {self.spheres_per_link}")
        if self.noslip_iterations < 0 or self.solver_iterations < 1:
            raise MjcfError(
                f"mjcf options need noslip_iterations >= 0 and solver_iterations >= 1, got "
                f"{self.noslip_iterations}, {self.solver_iterations}"
            )


@dataclass(frozen=True)
class Servo:
    """The AX-12A of a yaw joint as a MuJoCo position actuator (SI)."""

    kp_nm_per_rad: float  # torque limit / compliance slope
    torque_limit_nm: float
    damping_nm_s_per_rad: float  # stall torque / no-load speed (the motor's back EMF)


def servo(robot: Robot) -> Servo:
    """The servo constants of robot.yaml's actuator (registers and supply voltage included)."""
    a = robot.actuator
    tau = a.torque_limit_nm
    if a.slope_rad <= 0:
        raise MjcfError("the MuJoCo servo needs compliance_slope > 0 (its gain is limit / slope)")
    return Servo(tau / a.slope_rad, tau, a.stall_torque_nm / a.no_load_speed_rad_s)


def sphere_offsets(length: float, x_front: float, n: int) -> np.ndarray:
    """x of n ground spheres in a link's frame: midpoints of n equal parts of the link."""
    return x_front - (np.arange(n) + 0.5) * length / n


def link_of_body(k: int) -> int:
    """Planar (rigid, yaw-cut) link index of URDF link k: pitch joints are held."""
    return (k + 1) // 2


def _el(parent: ET.Element, tag: str, **attrib: str) -> ET.Element:
    return ET.SubElement(parent, tag, attrib)


def _contact_attrs(solref: str, solimp: str) -> dict[str, str]:
    return {"solref": solref, "solimp": solimp, "solmix": "1"}


def robot_mjcf(
    robot: Robot,
    arena: Arena | None = None,
    options: MjcfOptions | None = None,
    ground_depth_m: np.ndarray | Sequence[float] | float = 2e-4,
    limits: Mapping[str, tuple[float, float]] | None = None,
) -> str:
    """The MJCF (XML text) of the robot on the ground among the arena's posts and walls.

    ``limits``: joint name -> (lower, upper) rad, what the driver enforces (as the URDF's:
    ``oal_driver.bus.enforced_limits_rad``); None: robot.yaml's +-limit_rad.

    ``ground_depth_m``: how deep each ground sphere sits in the ground (one value, or one per sphere
    head to tail); its normal force follows from it (the engine calibrates it to the weight).
    """
    opts = options or MjcfOptions()

    def joint_range(j: Joint) -> str:
        lo, hi = (-j.limit_rad, j.limit_rad) if limits is None else limits[j.name]
        return f"{_num(lo)} {_num(hi)}"
    opts.check()
    if robot.physics.mu_t != robot.physics.mu_n:
        raise MjcfError(
            f"the MuJoCo model has isotropic Coulomb friction; robot.yaml has mu_t {robot.physics.mu_t} "
            f"!= mu_n {robot.physics.mu_n}"
        )
    boxes = link_boxes(robot)
    n_spheres = len(boxes) * opts.spheres_per_link
    depth = np.broadcast_to(np.asarray(ground_depth_m, dtype=float), (n_spheres,))
    if not np.all(np.isfinite(depth)) or np.any(depth <= 0) or np.any(depth >= opts.sphere_radius_m):
        raise MjcfError(f"ground depths must be in (0, sphere radius {opts.sphere_radius_m} m)")
    h = 0.5 * robot.width_m
    mu = robot.physics.mu_t
    sv = servo(robot)
    root = ET.Element("mujoco", model=robot.name)
    root.append(
        ET.Comment(
            f" generated by oal_description.mjcf from {robot.source.name if robot.source else 'a robot'}"
            f"{' and arena ' + arena.name if arena else ''}; do not edit (docs/mujoco.md) "
        )
    )
    _el(root, "compiler", angle="radian", inertiafromgeom="false", autolimits="true")
    option = _el(
        root,
        "option",
        timestep=_num(opts.timestep_s),
        integrator="implicitfast",
        cone="elliptic",
        noslip_iterations=str(opts.noslip_iterations),
        iterations=str(opts.solver_iterations),
        gravity=_xyz(0.0, 0.0, -robot.physics.gravity_m_s2),
    )
    _el(option, "flag", energy="disable")
    ground_contact = _contact_attrs(
        f"{_num(-opts.ground_stiffness)} {_num(-1.0 / opts.timestep_s)}",
        f"{_num(D_MIN)} {_num(D_MIN)} 0.001 0.5 2",
    )
    friction_ref = f"-1 {_num(-opts.friction_damping)}"  # direct form (friction has no position term)
    obstacle_contact = _contact_attrs(f"{_num(opts.obstacle_timeconst_s)} 1", "0.9 0.95 0.001 0.5 2")
    world = _el(root, "worldbody")
    _el(world, "geom", name="ground", type="plane", size="0 0 1", contype="0", conaffinity="0")
    if arena is not None:
        _obstacles(world, arena, robot, opts, obstacle_contact)
    parent = world
    k_sphere = 0
    for k, box in enumerate(boxes):
        if k == 0:
            body = _el(parent, "body", name=box.name, pos=_xyz(0.0, 0.0, h))
            _el(body, "joint", name="root_x", type="slide", axis="1 0 0", damping="0")
            _el(body, "joint", name="root_y", type="slide", axis="0 1 0", damping="0")
            _el(body, "joint", name="root_yaw", type="hinge", axis="0 0 1", damping="0")
        else:
            prev = boxes[k - 1]
            body = _el(parent, "body", name=box.name, pos=_xyz(prev.x_front - prev.length, 0.0, 0.0))
            j = robot.joints[k - 1]
            if j.axis == "yaw":
                _el(
                    body,
                    "joint",
                    name=j.name,
                    type="hinge",
                    axis=AXIS_XYZ["yaw"],
                    range=joint_range(j),
                    damping=_num(sv.damping_nm_s_per_rad),
                )
            elif opts.pitch_joints:
                _el(
                    body,
                    "joint",
                    name=j.name,
                    type="hinge",
                    axis=AXIS_XYZ["pitch"],
                    range=joint_range(j),
                )
        inertia = _box_inertia(box.mass, box.length, robot.width_m, robot.width_m)
        _el(
            body,
            "inertial",
            pos=_xyz(box.x_front - box.length / 2.0, 0.0, 0.0),
            mass=_num(box.mass),
            diaginertia=_xyz(*(float(inertia[a]) for a in ("ixx", "iyy", "izz"))),
        )
        _el(
            body,
            "geom",
            name=f"capsule_{k}",
            type="capsule",
            size=_num(h),
            fromto=_xyz(box.x_front, 0.0, 0.0, box.x_front - box.length, 0.0, 0.0),
            contype=str(OBSTACLE_BIT),
            conaffinity="0",
            condim="1",
            rgba="0.15 0.15 0.15 1",
            **obstacle_contact,
        )
        for x in sphere_offsets(box.length, box.x_front, opts.spheres_per_link):
            z = -h + opts.sphere_radius_m - float(depth[k_sphere])
            _el(
                body,
                "geom",
                name=f"foot_{k_sphere}",
                type="sphere",
                size=_num(opts.sphere_radius_m),
                pos=_xyz(float(x), 0.0, z),
                contype="0",
                conaffinity="0",
                rgba="0.8 0.3 0.1 1",
            )
            k_sphere += 1
        parent = body
    # the feet meet the ground in explicit pairs: solreffriction is a pair setting
    pairs = _el(root, "contact")
    for i in range(n_spheres):
        _el(
            pairs,
            "pair",
            geom1=f"foot_{i}",
            geom2="ground",
            condim="3",
            friction=f"{_num(mu)} {_num(mu)} 0 0 0",
            solreffriction=friction_ref,
            solref=ground_contact["solref"],
            solimp=ground_contact["solimp"],
        )
    actuators = _el(root, "actuator")
    for j in robot.yaw_joints:
        _el(
            actuators,
            "position",
            name=f"servo_{j.name}",
            joint=j.name,
            kp=_num(sv.kp_nm_per_rad),
            forcerange=f"{_num(-sv.torque_limit_nm)} {_num(sv.torque_limit_nm)}",
            ctrlrange=joint_range(j),
        )
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def _obstacles(
    world: ET.Element, arena: Arena, robot: Robot, opts: MjcfOptions, contact: dict[str, str]
) -> None:
    """Posts as vertical capsules, walls as thin boxes behind their segment (away from the start)."""
    tall = 2.0 * robot.width_m
    for i, (cx, cy) in enumerate(np.asarray(arena.posts, dtype=float).reshape(-1, 2)):
        _el(
            world,
            "geom",
            name=f"post_{i}",
            type="capsule",
            size=_num(arena.post_radius_m),
            fromto=_xyz(float(cx), float(cy), -tall, float(cx), float(cy), 2.0 * tall),
            contype="0",
            conaffinity=str(OBSTACLE_BIT),
            condim="1",
            rgba="0.2 0.4 0.8 1",
            **contact,
        )
    start = np.asarray(arena.start_pose[:2], dtype=float)
    for i, (p, q) in enumerate(np.asarray(arena.walls, dtype=float).reshape(-1, 2, 2)):
        u = q - p
        length = float(np.hypot(*u))
        u = u / length
        n = np.array([-u[1], u[0]])
        if float((start - p) @ n) > 0:  # the normal toward the robot's side; the box lies behind
            n = -n
        centre = 0.5 * (p + q) + 0.5 * opts.wall_thickness_m * n
        _el(
            world,
            "geom",
            name=f"wall_{i}",
            type="box",
            size=_xyz(0.5 * length, 0.5 * opts.wall_thickness_m, tall),
            pos=_xyz(float(centre[0]), float(centre[1]), tall),
            euler=_xyz(0.0, 0.0, math.atan2(u[1], u[0])),
            contype="0",
            conaffinity=str(OBSTACLE_BIT),
            condim="1",
            rgba="0.5 0.5 0.5 1",
            **contact,
        )
