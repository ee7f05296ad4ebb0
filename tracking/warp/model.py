"""One MJWarp model for many identities: which fields differ between humanoids of one tree.

Every world carries its own identity in ONE ``mujoco_warp.Model``. MJWarp gives the per-world
fields of a model a leading batch dimension (``types.Model`` fields whose shape starts with "*",
indexed ``worldid % shape[0]``: body_pos/ipos/iquat/mass/inertia/invweight0/subtreemass,
geom_size/pos/quat/rbound/aabb, actuator_gainprm/biasprm/forcerange/acc0, qpos0, ...).
Humanoids of different identities share the kinematic tree, so ``put_model`` with
``batch_sizes={field: nworld}`` and each world's rows copied from its own compiled MjModel
simulate all identities in one launch. Of the unbatched fields only ``dof_length`` and (MJWarp
>= 4.2) ``bvh_aabb`` differ between identities, and MJWarp reads neither here
(``_UNBATCHED_UNUSED``).
Why not one model per identity group: see ``docs/gpu.md`` (measured by
``benchmarks/tracking_gpu.py --groups``): a group of g identities needs g separate step
launches of nworld / g worlds each, which leaves the GPU idle below ~4096 worlds per launch.

``tree_key`` says which MjModels can share one batched model; ``identity_fields`` which of
their fields get one row per world.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Sequence

import mujoco
import numpy as np
from mujoco_warp._src import types, warp_util

_UNBATCHED_UNUSED = frozenset({"dof_length", "bvh_aabb"})
"""Unbatched MJWarp Model fields that may differ between identities because they are unused
here: dof_length weights velocities only for sleeping (mujoco_warp set_const docstring);
bvh_aabb, the static bounding boxes of each body's geoms (MJWarp >= 4.2), is read only by the
SDF and mesh collisions (mujoco_warp collision_sdf.py), and the humanoid's geoms are primitives."""


def model_fields() -> tuple[list[str], list[str]]:
    """(batchable, shared) names of MJWarp Model array fields that MjModel also has."""
    batchable: list[str] = []
    shared: list[str] = []
    for f in dataclasses.fields(types.Model):
        if not warp_util.is_array_spec(f.type):
            continue
        shape = getattr(f.type, "shape", ())
        (batchable if shape and shape[0] == "*" else shared).append(f.name)
    return batchable, shared


def tree_key(model: mujoco.MjModel) -> tuple:
    """Jobs whose models have equal keys can share one batched MJWarp model."""
    _, shared = model_fields()
    digest = hashlib.sha1()
    for name in shared:
        if name in _UNBATCHED_UNUSED or not hasattr(model, name):
            continue
        value = getattr(model, name)
        if isinstance(value, np.ndarray):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(value).tobytes())
    opt = model.opt
    scalars = (model.nq, model.nv, model.nu, model.nbody, model.ngeom, model.nmocap, model.nsensordata,
               model.neq, opt.timestep, opt.integrator, opt.solver, opt.cone, opt.iterations,
               opt.ls_iterations, opt.tolerance, tuple(opt.gravity), opt.disableflags, opt.enableflags)
    return scalars + (digest.hexdigest(),)


def identity_fields(models: Sequence[mujoco.MjModel]) -> list[str]:
    """Batchable fields whose values differ between ``models`` (those get one row per world)."""
    batchable, _ = model_fields()
    out = []
    for name in batchable:
        if not hasattr(models[0], name):
            continue
        first = np.asarray(getattr(models[0], name))
        if any(not np.array_equal(first, np.asarray(getattr(m, name))) for m in models[1:]):
            out.append(name)
    return out
