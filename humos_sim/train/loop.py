"""The HUMOS training loop (HUMOS §3.2-3.5, §4.1): one cycle per step, checkpoints, resume, DDP.

``train(config, RunOptions(out_dir=...))`` runs ``options.steps`` optimisation steps
(counted from the start of the run, so ``--resume`` with the same ``--steps`` finishes the
same run). Per step: a global batch of clip indices from :class:`ClipOrder`, target
identities from :class:`TargetSampler` (both functions of the seed and the position only),
this rank's shard, one forward of the c-VAE under bf16 autocast on CUDA, the losses in
float32, AdamW. Rank 0 writes ``metrics.csv`` (one row per ``log_every`` steps; TensorBoard
too when it is installed), atomic checkpoints every ``checkpoint_every`` steps and at the
end, and ``model.pt`` (weights only) beside them.

Exact resume: a checkpoint holds the model, optimizer and scheduler states, the step, the
data order (epoch, position), and the RNG states of python, numpy, torch and CUDA of every
rank; in ``deterministic`` mode on the CPU a resumed run reproduces the uninterrupted one
bit for bit (tested with ``kill -9``).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import json
import logging
import math
import os
import random
import time
from pathlib import Path
from typing import Callable, Iterator, Literal

import numpy as np
import torch
from tqdm.auto import tqdm

from humos_sim.body import BatchPoser, load_body
from humos_sim.body.identity import ANNY_FIELDS, PRESETS, Identity
from humos_sim.errors import InputError
from humos_sim.model import weights
from humos_sim.model.config import HumosConfig, TargetConfig
from humos_sim.model.cvae import HumosCVAE, parameter_count
from humos_sim.options import check_types, positive
from humos_sim.train import checkpoint as ckpt
from humos_sim.train.data import ClipSet, build_clip_set, default_source_identity
from humos_sim.train.ddp import (
    DistInfo,
    barrier,
    distributed_session,
    mean_across_ranks,
    shard,
)
from humos_sim.train.features import feature_codec
from humos_sim.train.losses import FeatureCodec, TargetBodies, total_loss
from humos_sim.train.sampling import ClipOrder, TargetSampler, sample_anny_adults, step_generator
from humos_sim.train.synthetic import SyntheticBank, SyntheticPoser

log = logging.getLogger(__name__)
METRICS_FILE = "metrics.csv"
CONFIG_FILE = "config.json"
METRIC_FIELDS = (
    "step", "epoch", "lr", "total", "cycle", "rot", "pos", "kl", "latent", "recon", "content",
    "physics", "penetrate", "float", "slide", "dyn", "grad_norm", "samples_per_s", "elapsed_s",
)
"""Columns of metrics.csv (loss terms as in HUMOS eq. 1-9; blank when a term is off)."""


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How to run a config (the ``humos-sim train`` flags)."""

    out_dir: Path
    """Run directory: checkpoints, model.pt, metrics.csv, config.json."""
    steps: int | None = None
    """Total optimisation steps of the run (None: ``config.train.steps``)."""
    device: Literal["auto", "cuda", "cpu"] = "auto"
    """'cuda', 'cpu' or 'auto' (CUDA when available)."""
    resume: bool = False
    """Continue from the newest checkpoint in ``out_dir`` (fresh start when there is none)."""
    seed: int = 0
    """Seed of the model initialisation, data order, target identities, dropout and sampling."""
    deterministic: bool = False
    """``torch.use_deterministic_algorithms`` (and cuBLAS workspace config on CUDA)."""
    progress: bool = True
    """tqdm progress bar on rank 0."""
    time_limit_s: float | None = None
    """Stop (with a checkpoint) once this much wall time has passed: for bounded sessions."""

    def validate(self, prefix: str = "") -> RunOptions:
        check_types(self, prefix)
        positive(self, "steps", "time_limit_s", prefix=prefix)
        return self


@dataclasses.dataclass
class TrainResult:
    step: int
    """Completed steps."""
    last_metrics: dict[str, float]
    checkpoint: Path | None
    model_file: Path | None


# ---- set-up helpers -------------------------------------------------------------------------
def resolve_device(name: str, info: DistInfo) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise InputError("--device cuda: no CUDA device is available")
        return torch.device("cuda", info.local_rank)
    if name != "cpu":
        raise InputError(f"--device: expected 'cuda', 'cpu' or 'auto', got {name!r}")
    return torch.device("cpu")


@contextlib.contextmanager
def deterministic_mode(enabled: bool) -> Iterator[None]:
    """Deterministic kernels (CPU and CUDA) inside the block; torch's global flags are restored
    on exit. cuBLAS needs its workspace config set before its first use."""
    saved = (torch.are_deterministic_algorithms_enabled(), torch.backends.cudnn.benchmark,
             torch.backends.cudnn.deterministic)
    if enabled:
        os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    torch.use_deterministic_algorithms(enabled)
    torch.backends.cudnn.benchmark = not enabled
    torch.backends.cudnn.deterministic = enabled
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(saved[0])
        torch.backends.cudnn.benchmark, torch.backends.cudnn.deterministic = saved[1:]


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def bank_identities(cfg: TargetConfig) -> list[Identity]:
    """The K target identities of a bank: the named presets first (realistic adults, see
    humos_sim.body.identity.PRESETS), then draws from the adult distribution (``bank_seed``)."""
    names = list(PRESETS)[: cfg.bank_size]
    identities = [Identity.preset(n) for n in names]
    extra = cfg.bank_size - len(identities)
    if extra > 0:
        drawn = sample_anny_adults(extra, cfg, torch.Generator().manual_seed(cfg.bank_seed))
        identities += [Identity.anny(name=f"bank-{i}", **dict(zip(ANNY_FIELDS, map(float, v))))
                       for i, v in enumerate(drawn)]
    return identities


def make_target_bodies(config: HumosConfig, device: torch.device) -> TargetBodies | None:
    """The bodies M̂_A→B is posed on (None when no physics/dyn term is active)."""
    if not config.loss.needs_body:
        return None
    tcfg = config.target
    if config.loss.body_model == "synthetic":
        if tcfg.bank_size == 0:
            return TargetBodies(pose_fn=SyntheticPoser())
        vectors = torch.tensor([i.vector() for i in bank_identities(tcfg)], dtype=torch.float64)
        return TargetBodies(bank=SyntheticBank(vectors.to(device)))

    bodies = [load_body(identity, config.loss.mesh) for identity in bank_identities(tcfg)]
    return TargetBodies(bank=BatchPoser(bodies).to(device, torch.float32))


def default_codec() -> FeatureCodec:
    """The feature layout of humos_sim.data.features as the losses need it."""
    return feature_codec()


def learning_rate_factor(warmup_steps: int) -> Callable[[int], float]:
    """Linear warm-up to 1 over ``warmup_steps``, then constant (HUMOS §4.1: fixed lr)."""
    def factor(step: int) -> float:
        return 1.0 if warmup_steps <= 0 else min(1.0, (step + 1) / warmup_steps)
    return factor


# ---- metrics ------------------------------------------------------------------------------------
class MetricsLog:
    """metrics.csv (append; on resume rows past the checkpoint are dropped) + TensorBoard."""

    def __init__(self, run_dir: Path, resume_step: int | None, enabled: bool):
        self.enabled = enabled
        self.path = run_dir / METRICS_FILE
        self._file = None
        self._tb = None
        if not enabled:
            return
        rows = []
        if resume_step is not None and self.path.is_file():
            with self.path.open(newline="") as f:
                rows = [r for r in csv.DictReader(f) if _complete_row(r) and int(r["step"]) <= resume_step]
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=METRIC_FIELDS, extrasaction="ignore")
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, self.path)
        self._file = self.path.open("a", newline="")
        self._writer = csv.DictWriter(self._file, fieldnames=METRIC_FIELDS, extrasaction="ignore")
        try:
            from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415  (optional: tensorboard)
        except ImportError:  # TensorBoard is optional
            SummaryWriter = None
        if SummaryWriter is not None:
            self._tb = SummaryWriter(log_dir=str(run_dir / "tensorboard"), purge_step=resume_step)

    def write(self, row: dict[str, float]) -> None:
        if not self.enabled:
            return
        self._writer.writerow({k: _fmt(row.get(k)) for k in METRIC_FIELDS})
        self._file.flush()
        if self._tb is not None:
            for key, value in row.items():
                if key not in ("step", "epoch") and value is not None:
                    self._tb.add_scalar(f"train/{key}", value, int(row["step"]))

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
        if self._tb is not None:
            self._tb.close()


def _complete_row(row: dict) -> bool:
    """A whole row (a kill can tear the last line): integer step and the last column present."""
    return bool(row.get("step", "").isdigit() and row.get(METRIC_FIELDS[-1]))


def _fmt(value) -> str:
    if value is None:
        return ""
    if isinstance(value, int):
        return str(value)
    return f"{value:.8g}"


# ---- the loop ---------------------------------------------------------------------------------
class Trainer:
    """State of one training process; ``run`` does the work (see the module docstring)."""

    def __init__(self, config: HumosConfig, options: RunOptions, clips: ClipSet, codec: FeatureCodec,
                 bodies: TargetBodies | None = None, info: DistInfo | None = None):
        self.config = config.validate()
        self.options = options
        self.info = info or DistInfo()
        self.device = resolve_device(options.device, self.info)
        self.run_dir = Path(options.out_dir)
        self.total_steps = int(options.steps if options.steps is not None else config.train.steps)
        self.clips = clips
        self.codec = codec
        if clips.features.shape[-1] != config.model.feature_dim:
            raise ValueError(f"clips have {clips.features.shape[-1]} features, model.feature_dim is "
                             f"{config.model.feature_dim}")
        if clips.identities.shape[-1] != config.model.identity_dim:
            raise ValueError(f"clips have {clips.identities.shape[-1]}-d identities, model.identity_dim is "
                             f"{config.model.identity_dim}")
        self.bodies = bodies if bodies is not None else make_target_bodies(config, self.device)
        seed_everything(options.seed)
        self.model = HumosCVAE(config.model)
        mean, std = clips.statistics()
        self.model.set_normalization(mean, std)
        self.model.to(self.device)
        tc = config.train
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=tc.lr, betas=tuple(tc.betas),
                                           weight_decay=tc.weight_decay)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, learning_rate_factor(tc.warmup_steps))
        self.order = ClipOrder(len(clips), seed=options.seed)
        backend = "anny" if config.model.identity_dim == len(ANNY_FIELDS) else "smpl"
        bank = None if self.bodies is None else self.bodies.bank_vectors
        self.sampler = TargetSampler(config.target, config.model.identity_dim, backend=backend, bank=bank)
        self.step = 0
        # Dropout and reparameterisation noise differ per rank; the initial weights do not.
        torch.manual_seed(options.seed * 1000 + 1 + self.info.rank)
        self.net = self.model
        if self.info.distributed:
            from torch.nn.parallel import DistributedDataParallel  # noqa: PLC0415  (torch.distributed: only in DDP runs)

            ids = [self.device.index] if self.device.type == "cuda" else None
            self.net = DistributedDataParallel(self.model, device_ids=ids)

    # ---- checkpoints ------------------------------------------------------------------------
    def state(self) -> dict:
        """The full training state (RNG states of every rank gathered on each rank)."""
        rng = ckpt.capture_rng_state()
        if self.info.distributed:
            import torch.distributed as dist  # noqa: PLC0415  (only in DDP runs)

            gathered: list = [None] * self.info.world_size
            dist.all_gather_object(gathered, rng)
        else:
            gathered = [rng]
        return {
            "format": weights.CHECKPOINT_FORMAT, "step": self.step, "config": self.config.to_dict(),
            "model": self.model.state_dict(), "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(), "data_order": self.order.state_dict(),
            "rng": gathered, "world_size": self.info.world_size, "seed": self.options.seed,
        }

    def save(self) -> Path:
        state = self.state()  # collective: every rank takes part
        path = ckpt.checkpoint_path(self.run_dir, self.step)
        if self.info.is_main:
            ckpt.atomic_save(state, path)
            ckpt.atomic_save(weights.model_payload(state["config"], state["model"], self.step),
                             self.run_dir / weights.MODEL_FILE)
            ckpt.prune_checkpoints(self.run_dir, self.config.train.keep_checkpoints)
        barrier(self.info)
        return path

    def load(self, path: Path) -> None:
        # On the CPU: RNG states must stay CPU tensors; load_state_dict moves the rest.
        state = ckpt.load_checkpoint(path, map_location="cpu")
        saved = HumosConfig.from_dict(state["config"])
        if saved.model != self.config.model:
            raise InputError(f"{path}: the checkpoint's model config differs from this run's: "
                             f"{saved.model} vs {self.config.model}")
        if int(state.get("seed", self.options.seed)) != self.options.seed:
            raise InputError(f"{path}: written with --seed {state['seed']}, resumed with --seed {self.options.seed}")
        self.model.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.scheduler.load_state_dict(state["scheduler"])
        self.order.load_state_dict(state["data_order"])
        self.step = int(state["step"])
        rngs = state["rng"]
        if len(rngs) == self.info.world_size:
            ckpt.restore_rng_state(rngs[self.info.rank])
        else:
            log.warning("checkpoint from %d processes resumed on %d: RNG streams reseeded",
                        len(rngs), self.info.world_size)
            torch.manual_seed(self.options.seed * 1000 + 1 + self.info.rank + 7919 * self.step)

    # ---- one step ------------------------------------------------------------------------------
    def batch(self):
        """This rank's share of the next global batch and its targets."""
        global_batch = self.config.train.batch_size
        index = self.order.next_batch(global_batch)
        sources = self.clips.identities[index]
        targets = self.sampler.sample(sources, step_generator(self.options.seed, self.step))
        part = shard(global_batch, self.info)
        local = index[part]
        features = self.clips.features[local].to(self.device, non_blocking=True)
        identity_a = sources[part].to(self.device, torch.float32)
        identity_b = targets.vectors[part].to(self.device, torch.float32)
        target_index = None if targets.index is None else targets.index[part]
        return features, identity_a, identity_b, target_index

    def autocast(self):
        if self.device.type == "cuda" and self.config.train.amp == "bf16":
            return torch.autocast("cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def train_step(self) -> dict[str, torch.Tensor]:
        self.net.train()
        features, identity_a, identity_b, target_index = self.batch()
        with self.autocast():
            out = self.net(features, identity_a, identity_b, reconstruct=self.config.loss.recon > 0)
        loss, terms = total_loss(out, features, self.codec, self.config.loss, self.clips.fps,
                                 self.bodies, identity_b, target_index)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        clip = self.config.train.grad_clip if self.config.train.grad_clip > 0 else math.inf
        terms["grad_norm"] = torch.nn.utils.clip_grad_norm_(self.model.parameters(), clip).detach()
        self.optimizer.step()
        self.scheduler.step()
        self.step += 1
        return terms

    # ---- the run ---------------------------------------------------------------------------------
    def run(self) -> TrainResult:
        resume_from = ckpt.latest_checkpoint(self.run_dir)
        if resume_from is not None and not self.options.resume:
            raise InputError(f"{self.run_dir} already holds checkpoints ({resume_from.name}): pass --resume "
                             "to continue that run, or choose another --out")
        if resume_from is not None:
            self.load(resume_from)
        if self.info.is_main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            ckpt.remove_stale_temporaries(self.run_dir)
            _write_json(self.run_dir / CONFIG_FILE, self.config.to_dict())
        barrier(self.info)
        metrics = MetricsLog(self.run_dir, self.step if resume_from is not None else None, self.info.is_main)
        bar = _progress(self.total_steps, self.step, enabled=self.options.progress and self.info.is_main,
                        desc=f"train {self.config.name}")
        if self.info.is_main:
            log.info("model %s: %d parameters; %d clips; %d processes; device %s", self.config.name,
                     parameter_count(self.model), len(self.clips), self.info.world_size, self.device)
        started = time.monotonic()
        last: dict[str, float] = {}
        saved_step = self.step if resume_from is not None else None
        path = resume_from
        try:
            while self.step < self.total_steps:
                tick = time.monotonic()
                terms = self.train_step()
                tc = self.config.train
                if self.step % tc.log_every == 0 or self.step == self.total_steps:
                    values = {k: float(v) for k, v in terms.items()}
                    values = mean_across_ranks(values, self.info, self.device)
                    elapsed = time.monotonic() - tick
                    last = {**values, "step": self.step, "epoch": self.order.epoch,
                            "lr": self.scheduler.get_last_lr()[0],
                            "samples_per_s": tc.batch_size / max(elapsed, 1e-9),
                            "elapsed_s": time.monotonic() - started}
                    metrics.write(last)
                    bar.set_postfix(loss=f"{values['total']:.4g}", cycle=f"{values['cycle']:.4g}", refresh=False)
                bar.update(1)
                out_of_time = self._out_of_time(started)
                if self.step % tc.checkpoint_every == 0 or self.step == self.total_steps or out_of_time:
                    path = self.save()
                    saved_step = self.step
                if out_of_time:
                    break
        finally:
            bar.close()
            metrics.close()
        if saved_step != self.step:
            path = self.save()
        model_file = self.run_dir / weights.MODEL_FILE
        return TrainResult(self.step, last, path, model_file if model_file.is_file() else None)

    def _out_of_time(self, started: float) -> bool:
        """Rank 0's clock decides, so every rank stops at the same step."""
        limit = self.options.time_limit_s
        if limit is None:
            return False
        flag = torch.tensor([float(time.monotonic() - started >= limit)], device=self.device)
        if self.info.distributed:
            import torch.distributed as dist  # noqa: PLC0415  (only in DDP runs)

            dist.broadcast(flag, src=0)
        return bool(flag.item())


def _progress(total: int, initial: int, enabled: bool, desc: str):
    return tqdm(total=total, initial=initial, disable=not enabled, desc=desc, dynamic_ncols=True)


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def train(config: HumosConfig, options: RunOptions, *, clips: ClipSet | None = None,
          codec: FeatureCodec | None = None, bodies=None,
          source_identity: Callable | None = None) -> TrainResult:
    """Train ``config`` into ``options.out_dir`` (single process, or one rank under torchrun).

    ``clips`` default to ``build_clip_set(config.data, ...)``; ``bodies`` (a pose_fn callable,
    a BatchPoser-like bank or :class:`TargetBodies`) default to :func:`make_target_bodies`;
    ``source_identity(motion) -> Identity`` is the hook for the clips' source identities.
    """
    config.validate()
    options.validate()
    device_type = "cuda" if _wants_cuda(options.device) else "cpu"
    with distributed_session(device_type) as info, deterministic_mode(options.deterministic):
        codec = codec or default_codec()
        if clips is None:
            clips = build_clip_set(config.data, source_identity or default_source_identity, seed=options.seed)
        wrapped = None if bodies is None else TargetBodies.wrap(bodies)
        trainer = Trainer(config, options, clips, codec, wrapped, info)
        return trainer.run()


def prepare(config: HumosConfig, seed: int = 0) -> str:
    """Build a run's clips and target bodies once on the CPU (the body cache then serves the
    GPU run without anny); returns a one-line summary."""
    clips = build_clip_set(config.data, seed=seed)
    bodies = make_target_bodies(config, torch.device("cpu"))
    bank = None if bodies is None or bodies.bank_vectors is None else len(bodies.bank_vectors)
    return (f"{config.name}: {len(clips)} clips of {clips.features.shape[1]} frames; "
            f"target bodies: {'none' if bodies is None else (f'bank of {bank}' if bank else 'continuous')}")


def _wants_cuda(device: str) -> bool:
    return device == "cuda" or (device == "auto" and torch.cuda.is_available())
