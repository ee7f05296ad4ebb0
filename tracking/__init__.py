"""PD tracking of motions with shape-scaled MuJoCo humanoids: can this body perform this motion?

``track([(motion, identity), ...], TrackConfig(...))`` returns one ``TrackResult`` per pair
(``tracking.tracker``). The stages: ``tracking.reference`` (Motion -> per-step qpos/qvel),
``tracking.controller`` (model, controls, feed-forward), a backend behind
``tracking.backend.Backend`` (``tracking.mujoco_backend`` on the CPU, ``tracking.warp`` on
MuJoCo Warp; the records they exchange in ``tracking.types``) and ``tracking.metrics``
(trajectory -> ``TrackResult``, ``tracking.result``).
"""

from tracking.controller import TrackConfig
from tracking.reference import Reference, build_reference
from tracking.result import ClipMetrics, TrackResult
from tracking.tracker import Tracker, track

__all__ = ["ClipMetrics", "Reference", "TrackConfig", "TrackResult", "Tracker", "build_reference", "track"]
