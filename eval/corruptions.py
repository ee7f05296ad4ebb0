"""Named, parameterised, seeded corruptions of a Motion: known defects to test detectors with.

Each corruption breaks one physical property of a clean motion and leaves the rest as it was
(the verdict's benchmark, ``benchmarks/plausibility.py``, measures which criterion sees which;
docs/plausibility.md). Written ``NAME:VALUE`` (SI units, angles in degrees):

- ``float:DZ``: root raised by DZ m. Support: the feet never reach the floor, the body hangs
  in the air.
- ``sink:DZ``: root lowered by DZ m. Non-penetration: the feet stand DZ inside the floor.
- ``skate:V``: root drifts horizontally at V m/s (limbs unchanged). Friction: planted feet
  slide at V.
- ``speed:K``: played K times faster at the same fps (duration / K). Dynamics: velocities x K,
  accelerations x K^2 for the same body.
- ``jitter:DEG``: every joint rotation (root included) turned by white noise of RMS angle DEG.
  Smoothness: angular accelerations of order DEG x fps^2.
- ``teleport:D``: the root jumps D m sideways for one frame (the middle one). Continuity: a
  velocity spike of D x fps and back.
- ``lean:DEG``: whole body tilted by DEG forwards about its support point and held. Balance:
  the CoM, hence the ZMP, leaves the feet.

"Horizontal" directions are the clip's first-frame heading (``preprocess.heading_angle``):
``skate`` drifts forwards, ``teleport`` jumps to the body's left, ``lean`` tips forwards about
the point on the floor under the pelvis (per frame). ``jitter`` is the only random one; its
noise comes from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from humos_sim.data.motion import Motion
from humos_sim.data.preprocess import heading_angle, interpolate
from humos_sim.data.rotations import axis_angle_to_matrix, rot_x, rot_z
from humos_sim.errors import InputError

# name -> (unit, (lowest, highest) accepted value, mild severity, moderate severity). The
# limits are ours: beyond them a "corruption" is no longer a perturbation of the same motion
# (speed K <= 1 plays slower or backwards; lean past 45 degrees lies the body down). The two
# severities are ours, chosen so a mild one is a defect a careful eye can miss (2 cm, 0.1 m/s,
# 2 degrees, 10 cm) and a moderate one a defect a physics check must not miss; see
# docs/plausibility.md.
CORRUPTIONS: dict[str, tuple[str, tuple[float, float], float, float]] = {
    "float": ("m", (0.0, 2.0), 0.02, 0.05),
    "sink": ("m", (0.0, 2.0), 0.02, 0.05),
    "skate": ("m/s", (0.0, 10.0), 0.1, 0.3),
    "speed": ("x", (1.0, 10.0), 1.5, 2.0),
    "jitter": ("deg", (0.0, 45.0), 2.0, 5.0),
    "teleport": ("m", (0.0, 5.0), 0.1, 0.3),
    "lean": ("deg", (0.0, 45.0), 5.0, 10.0),
}


@dataclasses.dataclass(frozen=True)
class Corruption:
    """One corruption: ``name`` (a key of ``CORRUPTIONS``) and its ``value`` (unit there)."""

    name: str
    value: float

    @property
    def spec(self) -> str:
        return f"{self.name}:{self.value:g}"

    def apply(self, motion: Motion, seed: int = 0) -> Motion:
        """The corrupted copy of ``motion`` (named ``<name>+<spec>``)."""
        out = _APPLY[self.name](motion, self.value, seed)
        return out.replace(name=f"{motion.name}+{self.spec}")


def parse_corruption(spec: str) -> Corruption:
    """``"float:0.05"`` -> Corruption; a bad spec raises ``InputError`` naming the expected form."""
    text = str(spec).strip()
    name, sep, value_text = text.partition(":")
    if not sep or name not in CORRUPTIONS:
        raise InputError(f"corruption {text!r}: expected NAME:VALUE with NAME one of {', '.join(CORRUPTIONS)}, "
                         "e.g. float:0.05")
    unit, (low, high), _, _ = CORRUPTIONS[name]
    try:
        value = float(value_text)
    except ValueError:
        raise InputError(f"corruption {text!r}: VALUE must be a number ({unit}), got {value_text!r}") from None
    if not (math.isfinite(value) and low < value <= high):
        raise InputError(f"corruption {text!r}: VALUE must lie in ({low:g}, {high:g}] {unit}, got {value:g}")
    return Corruption(name, value)


def severities(name: str) -> tuple[Corruption, Corruption]:
    """The (mild, moderate) corruptions of ``name`` the benchmark uses."""
    _, _, mild, moderate = CORRUPTIONS[name]
    return Corruption(name, mild), Corruption(name, moderate)


def _heading(motion: Motion) -> np.ndarray:
    """Rotation about z by the first frame's heading (rest: facing -Y, left +X)."""
    return rot_z(heading_angle(motion.rotations[0, 0]))


def _shift(motion: Motion, offset: np.ndarray) -> Motion:
    return motion.replace(root_translation=motion.root_translation + offset)


def _float(motion: Motion, dz: float, seed: int) -> Motion:
    return _shift(motion, np.array([0.0, 0.0, dz]))


def _sink(motion: Motion, dz: float, seed: int) -> Motion:
    return _shift(motion, np.array([0.0, 0.0, -dz]))


def _skate(motion: Motion, speed: float, seed: int) -> Motion:
    forward = _heading(motion) @ np.array([0.0, -1.0, 0.0])
    return _shift(motion, motion.times[:, None] * speed * forward)


def _speed(motion: Motion, factor: float, seed: int) -> Motion:
    times = motion.times
    count = math.floor(motion.duration / factor * motion.fps + 1e-6) + 1
    if count < 3:
        raise InputError(f"corruption speed:{factor:g}: motion {motion.name!r} ({motion.num_frames} frames) "
                         "would keep fewer than 3 frames")
    root, rot = interpolate(times, motion.root_translation, motion.rotations,
                            np.minimum(np.arange(count) * factor / motion.fps, times[-1]))
    return motion.replace(root_translation=root, rotations=rot)


def _jitter(motion: Motion, degrees: float, seed: int) -> Motion:
    rng = np.random.default_rng(seed)
    # Each axis-angle component N(0, (DEG / sqrt 3)^2): the noise angle's RMS is DEG.
    noise = rng.normal(0.0, math.radians(degrees) / math.sqrt(3.0), size=motion.rotations.shape[:-1])
    return motion.replace(rotations=motion.rotations @ axis_angle_to_matrix(noise))


def _teleport(motion: Motion, distance: float, seed: int) -> Motion:
    root = motion.root_translation.copy()
    root[motion.num_frames // 2] += distance * (_heading(motion) @ np.array([1.0, 0.0, 0.0]))
    return motion.replace(root_translation=root)


def _lean(motion: Motion, degrees: float, seed: int) -> Motion:
    heading = _heading(motion)
    # Forward is -Y at rest: a forward tip turns +Z towards -Y, i.e. about +X by +angle.
    tilt = heading @ rot_x(math.radians(degrees)) @ heading.T
    pivot = motion.root_translation * np.array([1.0, 1.0, 0.0])
    root = pivot + (motion.root_translation - pivot) @ tilt.T
    rot = motion.rotations.copy()
    rot[:, 0] = tilt @ rot[:, 0]
    return motion.replace(root_translation=root, rotations=rot)


_APPLY = {"float": _float, "sink": _sink, "skate": _skate, "speed": _speed, "jitter": _jitter,
          "teleport": _teleport, "lean": _lean}
