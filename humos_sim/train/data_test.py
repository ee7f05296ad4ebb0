"""Training clips are grounded on their source bodies and pass HUMOS's support filter."""

import numpy as np

from humos_sim.body import load_body
from humos_sim.data import load_motion, preprocess
from humos_sim.train.data import ground_on_source_bodies


def test_motions_are_grounded_on_their_source_body_and_airborne_ones_dropped():
    walk = load_motion("deepmimic:walk")
    lifted = preprocess.translate(walk, (0.0, 0.0, 0.3))
    flip = load_motion("deepmimic:backflip")
    kept = ground_on_source_bodies([lifted, flip])
    assert [m.name for m in kept] == [walk.name]
    lowest, _ = preprocess.frame_heights(kept[0], load_body(walk.source_identity, "low"))
    assert abs(lowest.min()) < 1e-6
    # Only the vertical offset changed.
    np.testing.assert_allclose(kept[0].root_translation[:, :2], walk.root_translation[:, :2])
    assert [m.name for m in ground_on_source_bodies([flip], support_filter=False)] == [flip.name]
