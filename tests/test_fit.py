"""The DeepMimic source identity is the anny body whose bones best fit DeepMimic's skeleton."""

import numpy as np

from humos_sim.body.fit import _anny_joints, bone_lengths, fit_anny_identity
from humos_sim.data import load_motion
from humos_sim.data.deepmimic import SOURCE_PHENOTYPES, rest_skeleton


def test_fit_reproduces_the_shipped_deepmimic_identity():
    ident, rms = fit_anny_identity(rest_skeleton())
    assert rms < 0.04
    for key, value in SOURCE_PHENOTYPES.items():
        assert abs(ident.values[key] - value) < 1e-3, key
    # the fit beats the default adult presets

    adult = bone_lengths(_anny_joints([ident.values, dict(ident.values, height=0.38, gender=0.0)]))
    target = bone_lengths(rest_skeleton())
    errors = np.sqrt(((adult - target) ** 2).mean(-1))
    assert errors[0] <= errors[1]


def test_clips_carry_the_source_identity():
    motion = load_motion("deepmimic:walk")
    assert motion.source_identity is not None and motion.source_identity.values["height"] == 0.42
