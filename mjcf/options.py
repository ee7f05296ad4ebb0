"""Options of the shape-scaled humanoid (a small validated dataclass)."""

from __future__ import annotations

import dataclasses

from humos_sim.errors import InputError

ASSIST_MODES = ("weld", "actuators")


@dataclasses.dataclass(frozen=True)
class HumanoidOptions:
    timestep: float = 0.002
    """Physics step (s); 2 ms is the usual step for PD-tracked humanoids (SMPLSim, PHC)."""
    floor_friction: float = 1.0
    """Sliding friction of the floor and the body geoms (rubber/skin on floor, ~1; MuJoCo default)."""
    gain_scale: float = 1.0
    """Multiplier of the SMPLSim reference PD gains (after the mass scaling)."""
    reference_mass: float = 77.0
    """Body mass (kg) at which the SMPLSim reference gains hold; gains scale by mass / this."""
    armature: float = 0.01
    """Rotor inertia added to every hinge (kg m^2), stabilises light distal joints."""
    damping: float = 1.0
    """Passive viscous damping of every hinge (N m s / rad)."""
    torque_scale: float = 1.0
    """Multiplier of the per-group torque limits (N m)."""
    self_collision: bool = False
    """Collide body parts with each other (adjacent bodies always excluded). Off by default:
    retargeted motions often interpenetrate, and only ground contact matters for support."""
    joint_limits: bool = True
    """Enforce the human joint ranges (mjcf.humanoid.JOINT_RANGES_DEG)."""
    mocap_root: bool = False
    """Add a mocap body "root_target" pulling the pelvis for assisted tracking (assist_mode below)."""
    assist_solref: tuple[float, float] = (0.02, 1.0)
    """Spring-damper (timeconst s, dampratio) of the root assist: the weld's solref, or for
    assist_mode="actuators" kp = m w^2, kv = 2 dampratio m w with w = 1 / timeconst (m: body mass
    for translation, the rest inertia about the CoM per axis for rotation)."""
    assist_vertical_timeconst: float | None = None
    """assist_mode="actuators" only: time constant (s) of the translation along the target's z
    (the pelvis's up axis: vertical when upright), None for assist_solref's. A soft one (e.g.
    0.2 s: 1 % of the default stiffness) lets the floor carry the weight wherever the
    reference's feet float a little above it, so the residual measures the help needed to stay
    on the reference rather than how far its feet float."""
    assist_mode: str = "weld"
    """How the mocap root target pulls the pelvis: "weld" (equality "root_assist") or "actuators"
    (six position actuators "root_assist_<x|y|z|rx|ry|rz>" on a site transmission pelvis_site ->
    root_target_site, lengths in the target's frame, each with an actuatorfrc sensor of the same
    name, so mujoco.rollout records the assisting wrench every step)."""
    tracking_sensors: bool = False
    """Add the sensors PD tracking reads every step: the net floor contact wrench ("floor_wrench":
    count, force, torque, point; MuJoCo's netforce reduction, world frame, as exerted by the body
    on the floor) and, for every body not on skeleton.FOOT_SEGMENTS, its number of floor contacts
    ("floor_touch_<body>")."""

    def validate(self) -> "HumanoidOptions":
        for name in ("timestep", "floor_friction", "gain_scale", "reference_mass", "torque_scale"):
            value = getattr(self, name)
            if not value > 0:
                raise InputError(f"option {name!r}: expected a positive number, got {value!r}")
        for name in ("armature", "damping"):
            if not getattr(self, name) >= 0:
                raise InputError(f"option {name!r}: expected a number >= 0, got {getattr(self, name)!r}")
        if not (len(self.assist_solref) == 2 and all(v > 0 for v in self.assist_solref)):
            raise InputError(f"option 'assist_solref': expected (timeconst > 0, dampratio > 0), got {self.assist_solref!r}")
        if self.assist_mode not in ASSIST_MODES:
            raise InputError(f"option 'assist_mode': expected one of {ASSIST_MODES}, got {self.assist_mode!r}")
        if self.assist_vertical_timeconst is not None:
            if not self.assist_vertical_timeconst > 0:
                raise InputError("option 'assist_vertical_timeconst': expected None or a time constant > 0 s, "
                                 f"got {self.assist_vertical_timeconst!r}")
            if self.assist_mode != "actuators":
                raise InputError("option 'assist_vertical_timeconst': needs assist_mode 'actuators' (a weld "
                                 f"has one stiffness for all axes), got assist_mode {self.assist_mode!r}")
        if self.timestep > 0.01:
            raise InputError(f"option 'timestep': expected <= 0.01 s for stable PD tracking, got {self.timestep}")
        return self
