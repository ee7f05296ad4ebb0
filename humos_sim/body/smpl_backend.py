"""SMPL / SMPL-H backend (optional): user-supplied model files, loaded with ``smplx``.

smplx and the SMPL / SMPL-H model files are for non-commercial use only, so both stay
optional: ``pip install -e ".[smpl]"`` installs smplx, and the user puts the model files in
one directory, named as smplx expects them::

    DIR/SMPLH_{MALE,FEMALE,NEUTRAL}.pkl | .npz   (SMPL-H, preferred when present)
    DIR/SMPL_{MALE,FEMALE,NEUTRAL}.pkl           (SMPL)

(smplx's own per-type sub-folders ``DIR/smplh/`` and ``DIR/smpl/`` are accepted too). The
directory comes from ``set_model_dir`` (the CLI's ``--smpl-model-dir``, see
the global CLI flag ``humos-sim --smpl-model-dir DIR``) or else the ``HUMOS_SIM_SMPL_DIR`` environment variable.

smplx only reads the files: the shaped rest mesh is computed here from its buffers
(``v = v_template + shapedirs @ betas``, ``J = J_regressor @ v``), never with the model's
forward (its extra-joint selector indexes fixed SMPL vertex ids). SMPL's rest pose is
already a T-pose. The SMPL canonical frame (Y up, facing +Z, left +X) is turned into ours
(Z up, facing -Y, left +X); joints 0..21 are the SMPL-22 joints, and the skinning weights of
every further joint (SMPL's hands, SMPL-H's 30 finger joints) fold into its nearest
ancestor among them, i.e. into the wrists. Like the anny template, the mesh is grounded
(min z = 0) with the pelvis above the origin.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import pickle
from pathlib import Path

import numpy as np
import torch

from humos_sim.body.anny_backend import Template
from humos_sim.body.identity import Identity
from humos_sim.errors import InputError
from humos_sim.skeleton import NUM_JOINTS, PARENTS

log = logging.getLogger(__name__)

MODEL_DIR_ENV = "HUMOS_SIM_SMPL_DIR"
"""Environment variable naming the model directory (overridden by ``set_model_dir``)."""

SMPL_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""R_x(+90 deg): SMPL canonical (Y up, facing +Z, left +X) -> ours (Z up, facing -Y, left +X),
i.e. (x, y, z) -> (x, -z, y) -- the same change AMASS applies (CONTRACTS.md)."""

MODEL_FILES: tuple[tuple[str, str], ...] = (
    ("smplh", "SMPLH_{gender}.pkl"), ("smplh", "SMPLH_{gender}.npz"), ("smpl", "SMPL_{gender}.pkl"),
)
"""(model type, file name) in order of preference: SMPL-H first. File names and formats are
smplx's: its SMPL class reads only ``.pkl``, its SMPL+H class ``.pkl`` or ``.npz``."""

MANO_HAND_KEYS = ("hands_componentsl", "hands_componentsr", "hands_meanl", "hands_meanr")
"""Hand-pose PCA that smplx's SMPL+H class requires; AMASS's "extended SMPL+H" files lack it."""
MANO_HAND_DOF = 45  # 15 hand joints x 3 axis-angle components (MANO / SMPL-H)

SETUP_HINT = (
    'Install the optional extra with `pip install -e ".[smpl]"` (the smplx package; smplx and the '
    "SMPL/SMPL-H model files are licensed for non-commercial use only). Download the model files "
    "yourself (SMPL: https://smpl.is.tue.mpg.de, SMPL-H: https://mano.is.tue.mpg.de) and put them "
    "in one directory named SMPLH_{MALE,FEMALE,NEUTRAL}.pkl/.npz or SMPL_{MALE,FEMALE,NEUTRAL}.pkl; "
    f"point {MODEL_DIR_ENV} or --smpl-model-dir at that directory."
)

_model_dir: Path | None = None
"""Directory set by ``set_model_dir`` (takes precedence over the environment variable)."""


# ---- where the model files are ---------------------------------------------------------------
def set_model_dir(path: str | Path | None) -> None:
    """Use ``path`` as the SMPL model directory in this process (``None``: back to the env var)."""
    global _model_dir
    if path is None:
        _model_dir = None
        return
    path = Path(path).expanduser()
    if not path.is_dir():
        raise InputError(f"--smpl-model-dir: {str(path)!r} is not a directory. {SETUP_HINT}")
    _model_dir = path


def model_dir() -> Path:
    """The SMPL model directory: ``set_model_dir``'s, else ``$HUMOS_SIM_SMPL_DIR``."""
    if _model_dir is not None:
        return _model_dir
    value = os.environ.get(MODEL_DIR_ENV, "").strip()
    if not value:
        raise InputError(f"no SMPL model directory is set. {SETUP_HINT}")
    path = Path(value).expanduser()
    if not path.is_dir():
        raise InputError(f"{MODEL_DIR_ENV}={value!r} is not a directory. {SETUP_HINT}")
    return path


def find_model_file(gender: str) -> tuple[Path, str]:
    """(file, model type) for ``gender``: SMPL-H if present, else SMPL (see ``MODEL_FILES``)."""
    root = model_dir()
    tried = []
    for model_type, pattern in MODEL_FILES:
        name = pattern.format(gender=gender.upper())
        for folder in (root, root / model_type):
            path = folder / name
            tried.append(path.name if folder == root else f"{model_type}/{path.name}")
            if path.is_file():
                return path, model_type
    raise InputError(
        f"no SMPL model file for gender {gender!r} in {str(root)!r} (looked for {', '.join(tried)}). "
        + SETUP_HINT
    )


def model_fingerprint(gender: str) -> str:
    """Short hash of the model file in use (path, size, mtime): lets body caches notice a
    changed model directory."""
    path, _ = find_model_file(gender)
    stat = path.stat()
    payload = f"{path.resolve()}|{stat.st_size}|{stat.st_mtime_ns}"
    return hashlib.sha256(payload.encode()).hexdigest()[:16]


# ---- loading with smplx -----------------------------------------------------------------------
def _import_smplx():
    try:
        import smplx  # noqa: PLC0415  (optional, non-commercial)
    except ImportError:
        raise InputError(f"the SMPL backend needs the optional package 'smplx', which is not installed. "
                         f"{SETUP_HINT}") from None
    return smplx


def _read_raw(path: Path) -> dict:
    """The file's arrays as smplx reads them (pickle with latin1 encoding, or npz)."""
    if path.suffix == ".npz":
        with np.load(path, allow_pickle=True) as data:
            return {k: data[k] for k in data.files}
    with path.open("rb") as f:
        return dict(pickle.load(f, encoding="latin1"))


def _without_hand_pca(path: Path) -> dict:
    """A data struct for smplx from a SMPL+H file that lacks the MANO hand PCA: the hand pose
    is never used here (rest pose only), so an identity basis and zero mean stand in for it."""
    from smplx.utils import Struct  # noqa: PLC0415  (optional, non-commercial)

    data = _read_raw(path)
    data.setdefault("hands_componentsl", np.eye(MANO_HAND_DOF))
    data.setdefault("hands_componentsr", np.eye(MANO_HAND_DOF))
    data.setdefault("hands_meanl", np.zeros(MANO_HAND_DOF))
    data.setdefault("hands_meanr", np.zeros(MANO_HAND_DOF))
    return {"data_struct": Struct(**data)}


def _create(smplx, path: Path, model_type: str, gender: str, num_betas: int, extra: dict):
    """``smplx.create`` with its stdout (a shape-space warning) sent to the log, not to stdout
    (which may carry a command's JSON)."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        model = smplx.create(str(path), model_type=model_type, gender=gender, num_betas=num_betas,
                             ext=path.suffix.lstrip("."), dtype=torch.float64, **extra)
    if out.getvalue().strip():
        log.info("smplx: %s", out.getvalue().strip())
    return model


def load_model_arrays(path: Path, model_type: str, gender: str, num_betas: int) -> dict[str, np.ndarray]:
    """The model's rest-shape buffers, read through smplx: ``v_template (V,3)``,
    ``shapedirs (V,3,K)``, ``J_regressor (J,V)``, ``weights (V,J)``, ``faces (F,3)``,
    ``parents (J,)`` (SMPL canonical frame)."""
    smplx = _import_smplx()
    try:
        try:
            model = _create(smplx, path, model_type, gender, num_betas, {})
        except AttributeError as exc:
            if model_type != "smplh" or not any(k in str(exc) for k in MANO_HAND_KEYS):
                raise
            log.info("%s has no MANO hand PCA (AMASS-style SMPL+H file): using a neutral one", path)
            model = _create(smplx, path, model_type, gender, num_betas, _without_hand_pca(path))
    except ModuleNotFoundError as exc:
        raise InputError(
            f"SMPL model file {str(path)!r} needs the Python module {exc.name!r} to be read (the original "
            "SMPL .pkl files hold chumpy arrays): install it, or use a copy of the file with plain numpy arrays"
        ) from None
    except (AttributeError, KeyError, IndexError, ValueError, TypeError, OSError, EOFError,
            pickle.UnpicklingError) as exc:
        raise InputError(f"could not read SMPL model file {str(path)!r} with smplx: "
                         f"{type(exc).__name__}: {exc}") from None
    return {
        "v_template": model.v_template.detach().numpy().astype(np.float64),
        "shapedirs": model.shapedirs.detach().numpy().astype(np.float64),
        "J_regressor": model.J_regressor.detach().numpy().astype(np.float64),
        "weights": model.lbs_weights.detach().numpy().astype(np.float64),
        "faces": model.faces_tensor.numpy().astype(np.int64),
        "parents": model.parents.numpy().astype(np.int64),
    }


def _check_arrays(arrays: dict[str, np.ndarray], path: Path) -> None:
    """Shapes consistent with each other and SMPL's kinematic tree on joints 0..21."""
    v = arrays["v_template"].shape[0]
    joints = arrays["parents"].shape[0]
    expected = {"v_template": (v, 3), "J_regressor": (joints, v), "weights": (v, joints)}
    for key, shape in expected.items():
        if arrays[key].shape != shape:
            raise InputError(f"SMPL model file {str(path)!r}: {key} has shape {arrays[key].shape}, expected {shape}")
    faces = arrays["faces"]
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min() < 0 or faces.max() >= v:
        raise InputError(f"SMPL model file {str(path)!r}: faces must be (F, 3) indices into {v} vertices")
    if arrays["shapedirs"].shape[:2] != (v, 3):
        raise InputError(f"SMPL model file {str(path)!r}: shapedirs has shape {arrays['shapedirs'].shape}, "
                         f"expected ({v}, 3, K)")
    if joints < NUM_JOINTS or tuple(arrays["parents"][:NUM_JOINTS].tolist()) != PARENTS:
        raise InputError(f"SMPL model file {str(path)!r}: its first {NUM_JOINTS} joints do not form SMPL's "
                         f"kinematic tree (parents {arrays['parents'][:NUM_JOINTS].tolist()})")
    parents = arrays["parents"]
    if np.any((parents[1:] < 0) | (parents[1:] >= np.arange(1, joints))):
        raise InputError(f"SMPL model file {str(path)!r}: every joint's parent must precede it "
                         f"(parents {parents.tolist()})")


# ---- the template -------------------------------------------------------------------------------
def fold_weights(weights: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(V, J) skinning weights -> (V, 22): each joint >= 22 gives its weight to its nearest
    ancestor among the SMPL-22 joints; rows are renormalised to sum to 1. ``parents[j] < j``
    for j >= 1 (checked by ``_check_arrays``)."""
    to_body = np.zeros((weights.shape[1], NUM_JOINTS))  # joint -> SMPL-22 segment, one-hot rows
    for j in range(weights.shape[1]):
        a = j
        while a >= NUM_JOINTS:
            a = int(parents[a])
        to_body[j, a] = 1.0
    folded = weights @ to_body
    sums = folded.sum(1, keepdims=True)
    if (sums <= 0).any():
        raise InputError(f"SMPL model: {int((sums <= 0).sum())} vertices have no skinning weight")
    return folded / sums


def shaped_rest(arrays: dict[str, np.ndarray], betas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shaped rest vertices (V,3) and SMPL-22 joints (22,3) in SMPL's canonical frame."""
    verts = arrays["v_template"] + np.einsum("vck,k->vc", arrays["shapedirs"][:, :, : len(betas)], betas)
    joints = arrays["J_regressor"][:NUM_JOINTS] @ verts
    return verts, joints


def _usable_betas(identity: Identity, num_dirs: int, path: Path) -> np.ndarray:
    """The identity's betas that the loaded model has shape directions for (warns on dropped ones)."""
    betas = np.asarray(identity.betas, dtype=np.float64)
    if len(betas) > num_dirs and np.any(betas[num_dirs:] != 0.0):
        log.warning("identity has %d betas but smplx loaded %d shape directions from %s (smplx keeps at "
                    "most 10 for models with fewer than 300): betas %d.. are ignored",
                    len(betas), num_dirs, path, num_dirs)
    return betas[:num_dirs]


def build_template(identity: Identity, resolution: str = "full") -> Template:
    """Rest T-pose mesh, segment skinning weights and SMPL-22 joints for an SMPL identity."""
    if identity.backend != "smpl":
        raise ValueError(f"SMPL backend cannot build a {identity.backend!r} identity")
    if resolution == "low":
        raise InputError("resolution 'low' is not available for SMPL identities (SMPL has a single "
                         "6 890-vertex mesh): use resolution 'full'")
    if resolution != "full":
        raise InputError(f"resolution: expected 'full' for SMPL identities, got {resolution!r}")
    path, model_type = find_model_file(identity.gender)
    arrays = load_model_arrays(path, model_type, identity.gender, max(1, len(identity.betas)))
    _check_arrays(arrays, path)
    betas = _usable_betas(identity, arrays["shapedirs"].shape[2], path)
    verts, joints = shaped_rest(arrays, betas)
    verts, joints = verts @ SMPL_TO_WORLD.T, joints @ SMPL_TO_WORLD.T
    # Ground the rest mesh and put the pelvis above the origin (as the anny template).
    shift = np.array([-joints[0, 0], -joints[0, 1], -verts[:, 2].min()])
    return Template(
        vertices=verts + shift,
        faces=arrays["faces"],
        skin_weights=fold_weights(arrays["weights"], arrays["parents"]),
        joints=joints + shift,
    )


__all__ = [
    "MODEL_DIR_ENV", "SETUP_HINT", "SMPL_TO_WORLD",
    "build_template", "find_model_file", "fold_weights", "model_dir", "model_fingerprint", "set_model_dir",
]
