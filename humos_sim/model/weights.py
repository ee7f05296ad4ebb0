"""The weights-only model file (``model.pt``): what ``retarget``, ``sample`` and ``demo`` load.

It holds the config (``HumosConfig.to_dict``), the float32 CPU weights and the training step,
nothing else, so it is read with ``torch.load(weights_only=True)`` and a foreign file cannot run
code. Training writes it beside its checkpoints (``humos_sim.train.checkpoint``), whose format
this module also reads, from one's own run directory.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import torch

MODEL_FILE = "model.pt"
MODEL_FORMAT = "humos-sim/model/1"
CHECKPOINT_FORMAT = "humos-sim/checkpoint/1"


def model_payload(config_dict: dict, model_state: dict, step: int) -> dict:
    """The weights-only model file's content (float32 tensors on the CPU)."""
    state = {k: v.detach().to("cpu") for k, v in model_state.items()}
    return {"format": MODEL_FORMAT, "config": config_dict, "model": state, "step": step}


def read_model_file(path: Path | str, trusted: bool = False) -> dict:
    """``model.pt`` or a training checkpoint -> {"config", "model", "step"}.

    Loaded with ``weights_only=True`` (model files hold only tensors and plain types), so a
    foreign file cannot run code. A training checkpoint (its RNG states are not plain tensors)
    needs the full unpickler and is read only when ``trusted`` (e.g. one's own run directory)."""
    path = Path(path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError:
        if not trusted:
            raise ValueError(f"{path}: not a weights-only model file (pass the run's model.pt, "
                             "not a training checkpoint)") from None
        data = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(data, dict) or data.get("format") not in (CHECKPOINT_FORMAT, MODEL_FORMAT):
        raise ValueError(f"{path}: not a humos-sim model or checkpoint file")
    return {"config": data["config"], "model": data["model"], "step": int(data["step"])}
