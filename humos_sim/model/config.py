"""Configuration of the HUMOS c-VAE and of its training, with the named ablation presets.

Every field carries its source (HUMOS = the paper, Tripathi et al., ECCV 2024; sections, equations
and tables as numbered there). A run is described by one frozen :class:`HumosConfig` (the style
of every configuration, ``humos_sim.options``); named presets (:data:`PRESETS`) reproduce the
published model and the ablations of HUMOS Tab. 3, and modifiers override single fields:

    cycle+physics+dyn,zmp=humos,mesh=low        (``--config`` with comma-separated modifiers)
    --config cycle+physics+dyn --set zmp=humos --set train.lr=1e-4      (repeated ``--set``)

A modifier is ``KEY=VALUE`` where ``KEY`` is a dotted path ``section.field``
(e.g. ``model.latent_dim``, ``loss.dyn``) or one of the short aliases in :data:`ALIASES`
(``zmp``, ``mesh``, ``lr``, ``batch``, ``frames``, ``steps``). Tuple fields take ``;``-separated
items (``--set "train.betas=0.9;0.99"``).
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Any, Literal

from humos_sim import options
from humos_sim.io import read_json
from humos_sim.options import ConfigError, in_range, non_negative, positive
from humos_sim.skeleton import NUM_JOINTS

ROOT_FEATURES = 3  # root translation x, y, z (HUMOS §3: x_t ∈ R^3)
ROTATION_6D = 6  # 6D rotation representation (Zhou et al.; HUMOS §3)
ANNY_IDENTITY_DIM = 6  # anny phenotypes: gender, age, muscle, weight, height, proportions


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    """The transformer c-VAE (HUMOS §3.1; TEMOS-style encoder and decoder)."""

    feature_dim: int = ROOT_FEATURES + ROTATION_6D * NUM_JOINTS
    """Per-frame motion features: root translation (3) + 6D rotations of the 22 joints (HUMOS §3;
    humos_sim.data.features layout)."""
    identity_dim: int = ANNY_IDENTITY_DIM
    """Identity conditioning vector length: anny phenotypes (6, Identity.vector()); with the SMPL backend betas +
    gender one-hot (e.g. 10 + 3)."""
    identity_proj_dim: int = 64
    """Width of the linear identity projection concatenated with the motion features (HUMOS §3.2; HUMOS code)."""
    latent_dim: int = 256
    """Latent size d, also the transformer width (TEMOS: latent_dim = d_model = 256)."""
    encoder_layers: int = 6
    """Transformer encoder layers (HUMOS §4.1: 6)."""
    decoder_layers: int = 6
    """Transformer decoder layers (HUMOS §4.1: 6)."""
    num_heads: int = 4
    """Attention heads (TEMOS: 4)."""
    ff_size: int = 1024
    """Feed-forward width of each transformer layer (TEMOS: 1024)."""
    dropout: float = 0.1
    """Dropout in the transformer and positional encoding (TEMOS: 0.1)."""
    activation: Literal["gelu", "relu"] = "gelu"
    """Transformer activation (TEMOS: gelu)."""

    def validate(self, prefix: str = "model") -> ModelConfig:
        options.check_types(self, prefix)
        positive(self, "feature_dim", "identity_dim", "identity_proj_dim", "latent_dim", "encoder_layers",
                 "decoder_layers", "num_heads", "ff_size", prefix=prefix)
        if self.feature_dim < ROOT_FEATURES + ROTATION_6D or (self.feature_dim - ROOT_FEATURES) % ROTATION_6D:
            raise options.bad_value(f"{prefix}.feature_dim", "3 + 6*J", self.feature_dim)
        if self.latent_dim % self.num_heads:
            raise ConfigError(f"{prefix}.latent_dim ({self.latent_dim}) must be divisible by {prefix}.num_heads "
                              f"({self.num_heads})", field=f"{prefix}.latent_dim")
        if self.latent_dim % 2:
            raise options.bad_value(f"{prefix}.latent_dim", "an even width (sinusoidal encodings)", self.latent_dim)
        in_range(self, "dropout", 0.0, 1.0, high_open=True, prefix=prefix)
        return self

    @property
    def num_joints(self) -> int:
        """Joints whose 6D rotations are in the features."""
        return (self.feature_dim - ROOT_FEATURES) // ROTATION_6D


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """Loss weights (HUMOS eq. 9) and the physics variants of the ablations (HUMOS Tab. 3)."""

    cycle: float = 1.0
    """λ_cycle: geodesic rotation + smooth-L1 root cycle loss (HUMOS eq. 1-2, 9)."""
    physics: float = 1.0
    """λ_physics: penetrate + float + slide on M̂_A→B posed on body B (HUMOS §3.3, eq. 9)."""
    dyn: float = 1e-4
    """λ_dyn: Geman-McClure distance CoP-ZMP (HUMOS eq. 6, 9)."""
    pos_beta: float = 0.01
    """β (m) of the smooth-L1 root term L_pos (HUMOS eq. 2 writes an L1 norm, its text says smooth L1). torch's
    default β = 1 m makes it ½e² for every error under a metre: a 2 cm root error then pulls with 0.02, fifty
    times weaker than the L1 norm, and the decoded root jitters (twice the source's horizontal acceleration at β
    = 1). 1 cm keeps it L1 above a centimetre, smooth below."""
    kl: float = 1e-5
    """λ_KL: KL of both latents to N(0, I) (HUMOS eq. 7, 9)."""
    latent: float = 1e-2
    """λ_E: L1 between z_A and z_A→B (HUMOS eq. 8, 9)."""
    recon: float = 0.0
    """λ_recon: auto-encoding loss of D(z_A, I_A) against M_A (rotation + root, as L_cycle; TEMOS's reconstruction;
    not in HUMOS eq. 9, 0 = as published). Without it a model trained from scratch can sit at the data's mean
    pose: the cycle alone has that fixed point."""
    content: float = 0.0
    """λ_content: mean geodesic angle between the joint rotations (root orientation included) of M̂_A→B and M_A
    (ours, not in HUMOS eq. 9; 0 = as published). The cycle only asks M̂_A→B to encode M_A, not to look like it:
    fine-tuning the demo with λ_physics 10 decoded walks that stand still (root path 0.02 m over 3 s) and still
    cycled back. Retargeting keeps the rotations near the source's (the Simple baseline copies them); the
    physics terms move it off them."""
    zmp: Literal["standard", "humos"] = "standard"
    """ZMP formula: 'standard' (gravity (0,0,-9.81), docs/design.md) or 'humos' (the published code's
    upward-gravity computation)."""
    mesh: Literal["full", "low"] = "full"
    """Body mesh the physics terms use: 'full' (13 718 vertices) or 'low' (1 229, notoes_collapse10pc)."""
    body_model: Literal["anny", "synthetic"] = "anny"
    """Who poses M̂_A→B on body B: 'anny' (humos_sim.body.BatchPoser) or 'synthetic' (rigid boxes over a scaled
    skeleton; tests and smoke runs, no anny needed)."""

    def validate(self, prefix: str = "loss") -> LossConfig:
        options.check_types(self, prefix)
        non_negative(self, "cycle", "physics", "dyn", "kl", "latent", "recon", "content", prefix=prefix)
        positive(self, "pos_beta", prefix=prefix)
        return self

    @property
    def needs_body(self) -> bool:
        """Whether the step must pose M̂_A→B on body B (physics or dyn term active)."""
        return self.physics > 0 or self.dyn > 0


@dataclasses.dataclass(frozen=True)
class TargetConfig:
    """How target identities I_B are drawn (HUMOS §3.2: "a randomly sampled target identity").

    Realistic adult anny phenotypes (docs/design.md: age 2/3 = young adult, 0.5 = adolescent):
    gender ~ {0, 1} uniformly ('binary') or U(0, 1) ('continuous'); age ~ U(age_low, age_high);
    muscle, weight, height, proportions ~ shape_low + (shape_high - shape_low) * Beta(a, a)
    (a = shape_beta; a = 1 is uniform). A fraction ``shuffle_fraction`` of the targets are instead
    the identities of other clips of the same batch (shuffled). When the body model exposes an
    identity bank (K pre-built bodies), targets are bank indices drawn uniformly instead.
    """

    shuffle_fraction: float = 0.5
    """Fraction of targets taken from the batch's own identities, shuffled (HUMOS §3.2)."""
    gender: Literal["binary", "continuous"] = "binary"
    """anny gender: 'binary' ({0, 1}, 0 = male) or 'continuous' (U(0, 1))."""
    age_low: float = 0.6
    """Lower bound of the anny age phenotype (adult; 2/3 = young adult, docs/design.md)."""
    age_high: float = 0.75
    """Upper bound of the anny age phenotype."""
    shape_low: float = 0.1
    """Lower bound of muscle/weight/height/proportions (avoid anny's extremes)."""
    shape_high: float = 0.9
    """Upper bound of muscle/weight/height/proportions."""
    shape_beta: float = 1.0
    """Beta(a, a) shape of the phenotypes in [shape_low, shape_high]; 1 = uniform."""
    smpl_beta_std: float = 1.0
    """SMPL backend: betas ~ N(0, std²) (betas are unit-variance PCA coefficients)."""
    bank_size: int = 16
    """Pre-built target bodies K (the identity presets first, then draws from the distribution above); 0 = a fresh
    identity per sample (only for body models that pose any identity, e.g. 'synthetic')."""
    bank_seed: int = 0
    """Seed of the bank's drawn identities (fixed, so a resumed run gets the same bank)."""

    def validate(self, prefix: str = "target") -> TargetConfig:
        options.check_types(self, prefix)
        in_range(self, "shuffle_fraction", 0.0, 1.0, prefix=prefix)
        for lo, hi in (("age_low", "age_high"), ("shape_low", "shape_high")):
            a, b = getattr(self, lo), getattr(self, hi)
            if not 0.0 <= a <= b <= 1.0:
                raise ConfigError(f"{prefix}.{lo}/{hi}: expected 0 <= {lo} <= {hi} <= 1, got {a}, {b}",
                                  field=f"{prefix}.{lo}")
        positive(self, "shape_beta", "smpl_beta_std", prefix=prefix)
        non_negative(self, "bank_size", prefix=prefix)
        return self


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """Training clips (HUMOS §4.1)."""

    source: Literal["deepmimic", "synthetic"] = "deepmimic"
    """'deepmimic' (the vendored DeepMimic clips via humos_sim.data, + AMASS files in ``motions``) or 'synthetic'
    (procedural walking clips; tests and smoke runs)."""
    motions: tuple[str, ...] = ()
    """Extra motion specs for humos_sim.data.load_motion (e.g. AMASS .npz)."""
    clip_frames: int = 200
    """T: frames per training clip (HUMOS §4.1: 200)."""
    clip_stride: int = 0
    """Frames between the starts of consecutive clips of one motion (0 = clip_frames, no overlap)."""
    fps: float = 20.0
    """Frame rate of the clips (HUMOS §4.1: 20 fps)."""
    mirror: bool = True
    """Add left-right mirrored copies (HUMOS §4.1)."""
    synthetic_clips: int = 8
    """Number of procedural clips when source = 'synthetic'."""
    ground: bool = True
    """Ground each motion on its source body: lowest vertex over the sequence at z = 0 (low mesh; HUMOS §4.1); not
    for 'synthetic'."""
    support_filter: bool = True
    """With ground: drop motions failing HUMOS's support filter (§4.1: feet > 20 cm above ground in some frame);
    of the 20 vendored DeepMimic clips it drops 9 (flips, rolls, get-ups, jump)."""

    def validate(self, prefix: str = "data") -> DataConfig:
        options.check_types(self, prefix)
        positive(self, "clip_frames", "fps", "synthetic_clips", prefix=prefix)
        non_negative(self, "clip_stride", prefix=prefix)
        if self.clip_frames < 3:
            raise options.bad_value(f"{prefix}.clip_frames", ">= 3 frames (the ZMP needs them)", self.clip_frames)
        return self


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """Optimisation and run bookkeeping (HUMOS §4.1)."""

    lr: float = 1e-5
    """AdamW learning rate, fixed (HUMOS §4.1: 1e-5)."""
    weight_decay: float = 0.01
    """AdamW weight decay (torch default 0.01)."""
    betas: tuple[float, float] = (0.9, 0.999)
    """AdamW betas (torch defaults)."""
    warmup_steps: int = 0
    """Linear learning-rate warm-up steps, then constant (0 = fixed lr as published)."""
    grad_clip: float = 0.0
    """Clip the global gradient norm to this value (0 = off; not in HUMOS)."""
    batch_size: int = 60
    """Global batch size, split over DDP ranks (HUMOS §4.1: 60)."""
    steps: int = 100_000
    """Default number of optimisation steps (``--steps`` overrides)."""
    checkpoint_every: int = 1000
    """Write an atomic checkpoint every this many steps (and at the end)."""
    keep_checkpoints: int = 3
    """Checkpoints kept in the run directory (older ones are removed)."""
    amp: Literal["bf16", "off"] = "bf16"
    """Mixed precision for the transformer on CUDA: 'bf16' or 'off' (CPU always float32)."""
    log_every: int = 1
    """Write a metrics row every this many steps."""

    def validate(self, prefix: str = "train") -> TrainConfig:
        options.check_types(self, prefix)
        positive(self, "lr", "batch_size", "steps", "checkpoint_every", "keep_checkpoints", "log_every", prefix=prefix)
        non_negative(self, "weight_decay", "warmup_steps", "grad_clip", prefix=prefix)
        if not all(0.0 <= b < 1.0 for b in self.betas):
            raise options.bad_value(f"{prefix}.betas", "two numbers in [0, 1)", self.betas)
        return self


@dataclasses.dataclass(frozen=True)
class HumosConfig:
    """One HUMOS run: model, losses, target sampling, data and optimisation."""

    name: str = "cycle+physics+dyn"
    """Preset this config was built from, with its modifiers."""
    model: ModelConfig = ModelConfig()
    """The c-VAE."""
    loss: LossConfig = LossConfig()
    """Loss weights and variants."""
    target: TargetConfig = TargetConfig()
    """Target identity sampling."""
    data: DataConfig = DataConfig()
    """Training clips."""
    train: TrainConfig = TrainConfig()
    """Optimisation."""

    def validate(self) -> HumosConfig:
        """Check every section; returns self so calls chain."""
        options.check_types(self)
        for section in SECTIONS:
            getattr(self, section).validate(section)
        if self.loss.needs_body and self.loss.body_model == "anny" and self.target.bank_size == 0:
            raise ConfigError("target.bank_size: the anny body model poses a bank of pre-built bodies; "
                              "expected >= 1 (or loss.body_model=synthetic)", field="target.bank_size")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> HumosConfig:
        """Inverse of :meth:`to_dict` (a missing name reads "custom"); unknown keys are errors."""
        return options.from_dict(cls, {"name": "custom", **data}).validate()

    def with_overrides(self, overrides: typing.Iterable[str]) -> HumosConfig:
        """A copy with ``KEY=VALUE`` modifiers applied (see the module docstring)."""
        config, applied = self, []
        for item in overrides:
            key, raw = options.split_override(item)
            where = ALIASES.get(key, key)
            if where.partition(".")[0] not in SECTIONS or "." not in where:
                raise ConfigError(f"config modifier {item!r}: unknown key {key!r}; expected section.field "
                                  f"(sections {list(SECTIONS)}) or one of {sorted(ALIASES)}", field=key)
            config = options.set_field(config, where, raw)
            applied.append(f"{key}={raw}")
        if applied:
            config = dataclasses.replace(config, name=",".join([self.name, *applied]))
        return config.validate()


SECTIONS: dict[str, type] = {
    name: hint for name, hint in options.type_hints(HumosConfig).items() if dataclasses.is_dataclass(hint)}
"""Section name -> its dataclass, in field order."""
ALIASES: dict[str, str] = {
    "zmp": "loss.zmp", "mesh": "loss.mesh", "lr": "train.lr", "batch": "train.batch_size",
    "frames": "data.clip_frames", "steps": "train.steps",
}
"""Short modifier keys -> dotted config paths."""


def _published() -> HumosConfig:
    return HumosConfig(name="cycle+physics+dyn")


def _preset(name: str, values: dict[str, Any]) -> HumosConfig:
    """The published config with the fields at the dotted paths of ``values`` set."""
    config = _published()
    for where, value in values.items():
        config = options.set_field(config, where, value)
    return dataclasses.replace(config, name=name)


def _cycle() -> HumosConfig:
    return _preset("cycle", {"loss.physics": 0.0, "loss.dyn": 0.0})


def _cycle_physics() -> HumosConfig:
    return _preset("cycle+physics", {"loss.dyn": 0.0})


def _demo_small() -> HumosConfig:
    """All losses; a model small enough to ship (≈1.9 M parameters, ≈7.5 MB float32 weights)
    and the low-resolution mesh so a run of 10 minutes on one GPU makes progress."""
    return _preset("demo-small", {
        "model.latent_dim": 128, "model.ff_size": 512, "model.encoder_layers": 4, "model.decoder_layers": 4,
        "loss.mesh": "low",
        # The DeepMimic clips last 0.8-4.4 s (~40 s in all): 2 s windows every 0.5 s (78 clips with
        # mirroring, 88 % real frames) instead of HUMOS's 10 s windows (80 % padding here).
        "data.clip_frames": 40, "data.clip_stride": 10,
        # Keep the 9 airborne/floor clips the support filter would drop (20 clips in all): the demo
        # evaluates jumps and kicks; float is not pulled down above SUPPORT_HEIGHT anyway.
        "data.support_filter": False,
        # From scratch, the cycle alone sits at the clips' mean pose (cycle loss 0.74 = the mean
        # pose's, for 3 500 steps at lr 1e-4); the auto-encoding term and lr 3e-4 leave it within
        # 100 steps (cycle 0.60 at steps 80-120, cycle + recon only). Not HUMOS eq. 9.
        "loss.recon": 1.0,
        # Keeps M̂_A→B moving like M_A (loss.content): without it, 1 100 more CPU steps shrank the
        # retargeted walk's root path from 0.58 to 0.34 m (source 1.22 m); with it, 1.07 m (1.13 m
        # after 2 460 steps: step 4 218, which the shipped asset (step 7 758) continues; README).
        "loss.content": 1.0,
        "train.lr": 3e-4, "train.warmup_steps": 100, "train.steps": 20_000, "train.checkpoint_every": 500,
    })


def _tiny() -> HumosConfig:
    """Seconds on a CPU: tests and smoke runs; no anny, no data files (synthetic body and clips)."""
    return _preset("tiny", {
        "model.latent_dim": 32, "model.ff_size": 64, "model.identity_proj_dim": 8, "model.encoder_layers": 1,
        "model.decoder_layers": 1, "model.num_heads": 2, "model.dropout": 0.0,
        "loss.body_model": "synthetic", "target.bank_size": 0,
        "data.source": "synthetic", "data.clip_frames": 16, "data.synthetic_clips": 4,
        "train.lr": 3e-3, "train.batch_size": 4, "train.steps": 50, "train.checkpoint_every": 10,
        "train.keep_checkpoints": 100,
    })


PRESETS: dict[str, typing.Callable[[], HumosConfig]] = {
    "cycle+physics+dyn": _published,
    "published": _published,
    "cycle": _cycle,
    "cycle+physics": _cycle_physics,
    "demo-small": _demo_small,
    "tiny": _tiny,
}
"""Named configs: the published model (= ``cycle+physics+dyn``), the ablations of HUMOS Tab. 3,
``demo-small`` (the shipped demo checkpoint) and ``tiny`` (tests)."""


def get_config(spec: str, overrides: typing.Iterable[str] = ()) -> HumosConfig:
    """``NAME[,KEY=VALUE...]`` plus extra modifiers -> a validated config.

    ``NAME`` is a preset or a path to a JSON file written by :meth:`HumosConfig.to_dict`.
    """
    head, *mods = [part.strip() for part in str(spec).split(",") if part.strip()] or [""]
    if head in PRESETS:
        base = PRESETS[head]()
    elif head.endswith(".json"):
        base = HumosConfig.from_dict(read_json(head, "config file", ConfigError))
    else:
        raise ConfigError(f"unknown config {head!r}: expected one of {sorted(PRESETS)} or a .json file")
    return base.with_overrides([*mods, *overrides])


def describe(config: HumosConfig) -> str:
    """Human-readable listing of every field, its value and its documentation."""
    return "\n".join([f"config {config.name}", *(f"  {line}" for line in options.describe(config)
                                                 if not line.startswith("name = "))])
