"""The physics projection's configuration (``ProjectionConfig``) and what its search returns
per clip (``Plan``); the search itself is ``tracking.projection`` (docs/projection.md).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from humos_sim import options
from humos_sim.skeleton import JOINT_NAMES
from mjcf.humanoid import BODY_ORDER, JOINT_GROUP

GROUPS = ("legs", "torso", "arms", "wrists")
"""Joint groups with their own sampling sigma (``mjcf.humanoid.JOINT_GROUP``)."""


@dataclasses.dataclass(frozen=True)
class ProjectionConfig:
    """How the control search runs (defaults measured on the vendored clips, docs/projection.md)."""

    samples: int = 72
    """Rollouts per round (N); sample 0 is the current mean (72 on 0.05 s knots: 14, 13 and 14 of the
    14 planted upright clips stay up over three seeds at median MPJPEs of 47 / 44 / 47 mm; 48 gives
    53 / 61 mm over two seeds at two thirds of the compute; docs/projection.md)."""
    iterations: int = 3
    """Rounds per planning step (annealing: sigma shrinks by ``sigma_decay`` each round)."""
    knot_s: float = 0.05
    """Control knot spacing (s); offsets are linear between knots, one knot is committed per
    planning step (SAMCON's pieces are 0.1 s; measured: 0.05 s keeps the spin and dance_b up and
    the run and dance_a closer to the reference, docs/projection.md)."""
    horizon_s: float = 0.4
    """Look-ahead of one planning step (s), a multiple of ``knot_s``; one knot is committed."""
    sigma_rad: tuple[float, float, float, float] = (0.15, 0.1, 0.1, 0.05)
    """First-round standard deviation of the PD-target offsets (rad) per group of ``GROUPS``:
    legs, torso, arms, wrists (our choice: ~0.1 rad moves a leg's target by ~80 N m at kp=800)."""
    sigma_decay: float = 0.5
    """Sigma multiplier per round (annealed MPPI, DIAL-MPC)."""
    elite_fraction: float = 0.1
    """Share of the samples the mean is computed from (top-10 % softmax as in SPIDER)."""
    temperature: float = 3.0
    """Inverse temperature of the softmax over the elites, in units of their cost spread."""
    cost_every_steps: int = 10
    """Physics steps between evaluated states of a sample (20 ms at 2 ms)."""
    joint_scale_m: float = 0.05
    com_scale_m: float = 0.05
    root_scale_m: float = 0.05
    orientation_scale_rad: float = 0.1
    hinge_scale_rad: float = 0.1
    hinge_weight: float = 0.1
    effort_weight: float = 0.1
    fall_cost: float = 1.0e3
    """Cost scales and weights (our choice: errors of ~5 cm / ~6 deg cost 1, a fall dominates)."""
    fall_time_weight: float = 0.0
    """Grades a fall inside the horizon by when it happens: a sample that falls costs
    ``fall_cost`` times (1 + this weight times the share of the horizon left after its first
    fall), so where every sample falls the search keeps to those that fall last (SAMCON and
    DeepMimic reward survival time; our choice, 0: every fall costs the same, docs/projection.md)."""
    vertical_weight: float = 1.0
    """Weight of the vertical component in the CoM and root position errors (below 1: a reference
    whose feet float above the floor, which no body can follow, costs less; our choice)."""
    terminal_weight: float = 0.0
    """Extra weight of the horizon's last evaluated state in the average (a terminal cost: where
    the plan leaves the body matters for the steps after it; our choice; measured mixed, off,
    docs/projection.md)."""
    rescue_rounds: int = 3
    """Extra rounds of a planning step in which every sample so far fell inside the horizon
    (SAMCON-like retries where the plain search fails; our choice)."""
    rescue_scale: float = 2.0
    """Sigma multiplier of the first rescue round (then ``sigma_decay`` per round)."""
    refine_rounds: int = 0
    """Extra rounds of a planning step whose best sample still costs more than ``refine_cost``
    (without falling), at the last regular round's sigma: more search only where the tracking is
    poor (our choice)."""
    refine_cost: float = 10.0
    """Cost above which a planning step gets the ``refine_rounds`` (our choice: ~1.5x the scales
    on every term)."""
    backtracks: int = 0
    """How often the search of one clip may backtrack: when its committed body falls, the last
    ``backtrack_s`` seconds (times the backtrack's number: the second goes twice as far back) are
    dropped and searched again with fresh samples; when none is left, the attempt that got
    furthest is kept (SAMCON's backtracking, Liu et al. 2010; our choice, 0: the search stops
    at the first fall, docs/projection.md)."""
    backtrack_s: float = 0.3
    """How far the first backtrack goes back (s; rounded up to whole knots; our choice: a little
    less than ``horizon_s``, so the new search sees the fall coming)."""
    backtrack_scale: float = 2.0
    """Sigma multiplier of every round on the pieces searched again after a backtrack, up to
    where the body fell (our choice, as ``rescue_scale``: the same search again would mostly
    find the same fall; docs/projection.md)."""
    seed: int = 0
    """Seed of the sampling noise (each clip draws from its own generator of this seed)."""

    def validate(self, prefix: str = "") -> ProjectionConfig:
        options.check_types(self, prefix)
        options.positive(self, "samples", "iterations", "cost_every_steps", "knot_s", "horizon_s", "sigma_decay",
                         "temperature", "joint_scale_m", "com_scale_m", "root_scale_m", "orientation_scale_rad",
                         "hinge_scale_rad", "rescue_scale", "fall_cost", "refine_cost", "backtrack_s",
                         "backtrack_scale", prefix=prefix)
        options.non_negative(self, "rescue_rounds", "refine_rounds", "hinge_weight", "effort_weight", "terminal_weight",
                             "vertical_weight", "fall_time_weight", "backtracks", prefix=prefix)
        options.in_range(self, "elite_fraction", 0.0, 1.0, low_open=True, prefix=prefix)
        if not all(s >= 0 for s in self.sigma_rad):
            raise options.bad_value(options.path(prefix, "sigma_rad"), f"{len(GROUPS)} numbers >= 0 "
                                    f"({', '.join(GROUPS)})", self.sigma_rad)
        ratio = self.horizon_s / self.knot_s
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise options.bad_value(options.path(prefix, "horizon_s"), f"a multiple (>= 1) of knot_s={self.knot_s:g} s",
                                    self.horizon_s)
        return self

    def to_dict(self) -> dict:
        """The fields as JSON values (``sigma_rad`` a list)."""
        return {**dataclasses.asdict(self), "sigma_rad": list(self.sigma_rad)}


@dataclasses.dataclass(frozen=True, eq=False)
class Plan:
    """What the search produced for one clip."""

    control: np.ndarray
    """(nstep, ncontrol) optimised controls, ``control_spec`` layout."""
    knot_offsets: np.ndarray
    """(nknot, 63) PD-target offsets (rad) at the knots (knot k at step min(k K, nstep))."""
    knot_steps: np.ndarray
    """(nknot,) physics step of each knot."""
    committed_state: np.ndarray
    """(nknot, nstate) mjSTATE_FULLPHYSICS of the committed simulation at each knot."""
    rollouts: int
    """Sample rollouts run by the search."""
    physics_steps: int
    """Physics steps of the sample rollouts plus the committed steps."""
    wall_s: float
    """Wall-clock seconds of the search (a batch's time shared over its clips by physics steps)."""
    stopped_step: int | None
    """Step at which the committed simulation fell and the search stopped (controls are the
    open-loop ones after it), None when it searched to the end."""
    backtracks: int = 0
    """Backtracks the search made (``ProjectionConfig.backtracks``)."""


def joint_sigma(config: ProjectionConfig) -> np.ndarray:
    """(63,) first-round sigma of every hinge, qpos[7:] order."""
    by_group = dict(zip(GROUPS, config.sigma_rad))
    return np.array([by_group[JOINT_GROUP[JOINT_NAMES[j]]] for j in BODY_ORDER[1:] for _ in range(3)])
