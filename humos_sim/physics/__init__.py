"""Differentiable physics terms of HUMOS (HUMOS §3.3-3.4): CoM, ZMP, CoP and the losses.

torch throughout, batched over leading dimensions, float32/float64, CPU and CUDA.
See docs/CONTRACTS.md (humos_sim.physics) and docs/design.md (Physics terms).
"""

from humos_sim.physics.cop import center_of_pressure
from humos_sim.physics.losses import (
    dynamic_stability,
    float_loss,
    geman_mcclure,
    penetrate,
    physics_losses,
    slide,
)
from humos_sim.physics.pressure import pressure_weights
from humos_sim.physics.zmp import ZMPResult, center_of_mass, zmp

__all__ = [
    "ZMPResult",
    "center_of_mass",
    "center_of_pressure",
    "dynamic_stability",
    "float_loss",
    "geman_mcclure",
    "penetrate",
    "physics_losses",
    "pressure_weights",
    "slide",
    "zmp",
]
