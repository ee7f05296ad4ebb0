"""Configuration of the HUMOS c-VAE and of its training, with the named ablation presets.

Every field carries its source (seed = ``shared/seed/humos_paper.txt``). A run is described
by one :class:`HumosConfig`; named presets (:data:`PRESETS`) reproduce the published model
and the ablations of seed Tab. 3, and modifiers override single fields:

    cycle+physics+dyn,zmp=humos,mesh=low        (``--config`` with comma-separated modifiers)
    --config cycle+physics+dyn --set zmp=humos --set train.lr=1e-4      (repeated ``--set``)

A modifier is ``KEY=VALUE`` where ``KEY`` is a dotted path ``section.field``
(e.g. ``model.latent_dim``, ``loss.dyn``) or one of the short aliases in :data:`ALIASES`
(``zmp``, ``mesh``, ``lr``, ``batch``, ``frames``, ``steps``). Tuple fields take ``;``-separated
items (``--set "train.betas=0.9;0.99"``).
"""

from __future__ import annotations

import dataclasses
import math
import typing

from humos_sim.errors import InputError
from humos_sim.skeleton import NUM_JOINTS

ROOT_FEATURES = 3  # root translation x, y, z (seed §3: x_t ∈ R^3)
ROTATION_6D = 6  # 6D rotation representation (Zhou et al.; seed §3)
ANNY_IDENTITY_DIM = 6  # anny phenotypes: gender, age, muscle, weight, height, proportions


class ConfigError(InputError):
    """A configuration field has a bad value; the message names the field."""


def _field(default, doc: str, **kw):
    """A dataclass field whose docstring travels in its metadata (shown by ``describe``)."""
    if isinstance(default, (list, dict, set)):
        return dataclasses.field(default_factory=lambda: type(default)(default), metadata={"doc": doc}, **kw)
    return dataclasses.field(default=default, metadata={"doc": doc}, **kw)


@dataclasses.dataclass
class ModelConfig:
    """The transformer c-VAE (seed §3.1; TEMOS-style encoder and decoder)."""

    feature_dim: int = _field(
        ROOT_FEATURES + ROTATION_6D * NUM_JOINTS,
        "Per-frame motion features: root translation (3) + 6D rotations of the 22 joints "
        "(seed §3; humos_sim.data.features layout).")
    identity_dim: int = _field(
        ANNY_IDENTITY_DIM,
        "Identity conditioning vector length: anny phenotypes (6, Identity.vector()); "
        "with the SMPL backend betas + gender one-hot (e.g. 10 + 3).")
    identity_proj_dim: int = _field(
        64, "Width of the linear identity projection concatenated with the motion features (seed §3.2; HUMOS code).")
    latent_dim: int = _field(
        256, "Latent size d, also the transformer width (TEMOS: latent_dim = d_model = 256).")
    encoder_layers: int = _field(6, "Transformer encoder layers (seed §4.1: 6).")
    decoder_layers: int = _field(6, "Transformer decoder layers (seed §4.1: 6).")
    num_heads: int = _field(4, "Attention heads (TEMOS: 4).")
    ff_size: int = _field(1024, "Feed-forward width of each transformer layer (TEMOS: 1024).")
    dropout: float = _field(0.1, "Dropout in the transformer and positional encoding (TEMOS: 0.1).")
    activation: str = _field("gelu", "Transformer activation, 'gelu' or 'relu' (TEMOS: gelu).")

    def validate(self) -> None:
        _positive(self, "feature_dim", "identity_dim", "identity_proj_dim", "latent_dim",
                  "encoder_layers", "decoder_layers", "num_heads", "ff_size")
        if self.feature_dim < ROOT_FEATURES + ROTATION_6D or (self.feature_dim - ROOT_FEATURES) % ROTATION_6D:
            raise ConfigError(f"model.feature_dim: expected 3 + 6*J, got {self.feature_dim}")
        if self.latent_dim % self.num_heads:
            raise ConfigError(
                f"model.latent_dim ({self.latent_dim}) must be divisible by model.num_heads ({self.num_heads})")
        if self.latent_dim % 2:
            raise ConfigError(f"model.latent_dim: sinusoidal encodings need an even width, got {self.latent_dim}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"model.dropout: expected a number in [0, 1), got {self.dropout}")
        if self.activation not in ("gelu", "relu"):
            raise ConfigError(f"model.activation: expected 'gelu' or 'relu', got {self.activation!r}")

    @property
    def num_joints(self) -> int:
        """Joints whose 6D rotations are in the features."""
        return (self.feature_dim - ROOT_FEATURES) // ROTATION_6D


@dataclasses.dataclass
class LossConfig:
    """Loss weights (seed eq. 9) and the physics variants of the ablations (seed Tab. 3)."""

    cycle: float = _field(1.0, "λ_cycle: geodesic rotation + smooth-L1 root cycle loss (seed eq. 1-2, 9).")
    physics: float = _field(1.0, "λ_physics: penetrate + float + slide on M̂_A→B posed on body B (seed §3.3, eq. 9).")
    dyn: float = _field(1e-4, "λ_dyn: Geman-McClure distance CoP-ZMP (seed eq. 6, 9).")
    pos_beta: float = _field(
        0.01, "β (m) of the smooth-L1 root term L_pos (seed eq. 2 writes an L1 norm, its text says smooth L1). "
              "torch's default β = 1 m makes it ½e² for every error under a metre: a 2 cm root error then pulls "
              "with 0.02, fifty times weaker than the L1 norm, and the decoded root jitters (twice the source's "
              "horizontal acceleration at β = 1). 1 cm keeps it L1 above a centimetre, smooth below.")
    kl: float = _field(1e-5, "λ_KL: KL of both latents to N(0, I) (seed eq. 7, 9).")
    latent: float = _field(1e-2, "λ_E: L1 between z_A and z_A→B (seed eq. 8, 9).")
    recon: float = _field(
        0.0, "λ_recon: auto-encoding loss of D(z_A, I_A) against M_A (rotation + root, as L_cycle; TEMOS's "
             "reconstruction; not in seed eq. 9, 0 = as published). Without it a model trained from scratch "
             "can sit at the data's mean pose: the cycle alone has that fixed point.")
    content: float = _field(
        0.0, "λ_content: mean geodesic angle between the joint rotations (root orientation included) of "
             "M̂_A→B and M_A (ours, not in seed eq. 9; 0 = as published). The cycle only asks M̂_A→B to "
             "encode M_A, not to look like it: fine-tuning the demo with λ_physics 10 decoded walks that stand "
             "still (root path 0.02 m over 3 s) and still cycled back. Retargeting keeps the rotations near "
             "the source's (the Simple baseline copies them); the physics terms move it off them.")
    zmp: str = _field(
        "standard",
        "ZMP formula: 'standard' (gravity (0,0,-9.81), DESIGN.md) or 'humos' (the published code's "
        "upward-gravity computation).")
    mesh: str = _field(
        "full", "Body mesh the physics terms use: 'full' (13 718 vertices) or 'low' (1 229, notoes_collapse10pc).")
    body_model: str = _field(
        "anny",
        "Who poses M̂_A→B on body B: 'anny' (humos_sim.body.BatchPoser) or 'synthetic' "
        "(rigid boxes over a scaled skeleton; tests and smoke runs, no anny needed).")

    def validate(self) -> None:
        for name in ("cycle", "physics", "dyn", "kl", "latent", "recon", "content"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise ConfigError(f"loss.{name}: expected a finite weight >= 0, got {value}")
        if not math.isfinite(self.pos_beta) or self.pos_beta <= 0:
            raise ConfigError(f"loss.pos_beta: expected a finite length > 0 in m, got {self.pos_beta}")
        _choice(self, "zmp", ("standard", "humos"))
        _choice(self, "mesh", ("full", "low"))
        _choice(self, "body_model", ("anny", "synthetic"))

    @property
    def needs_body(self) -> bool:
        """Whether the step must pose M̂_A→B on body B (physics or dyn term active)."""
        return self.physics > 0 or self.dyn > 0


@dataclasses.dataclass
class TargetConfig:
    """How target identities I_B are drawn (seed §3.2: "a randomly sampled target identity").

    Realistic adult anny phenotypes (DESIGN.md: age 2/3 = young adult, 0.5 = adolescent):
    gender ~ {0, 1} uniformly ('binary') or U(0, 1) ('continuous'); age ~ U(age_low, age_high);
    muscle, weight, height, proportions ~ shape_low + (shape_high - shape_low) * Beta(a, a)
    (a = shape_beta; a = 1 is uniform). A fraction ``shuffle_fraction`` of the targets are instead
    the identities of other clips of the same batch (shuffled). When the body model exposes an
    identity bank (K pre-built bodies), targets are bank indices drawn uniformly instead.
    """

    shuffle_fraction: float = _field(
        0.5, "Fraction of targets taken from the batch's own identities, shuffled (seed §3.2).")
    gender: str = _field("binary", "anny gender: 'binary' ({0, 1}, 0 = male) or 'continuous' (U(0, 1)).")
    age_low: float = _field(0.6, "Lower bound of the anny age phenotype (adult; 2/3 = young adult, DESIGN.md).")
    age_high: float = _field(0.75, "Upper bound of the anny age phenotype.")
    shape_low: float = _field(0.1, "Lower bound of muscle/weight/height/proportions (avoid anny's extremes).")
    shape_high: float = _field(0.9, "Upper bound of muscle/weight/height/proportions.")
    shape_beta: float = _field(1.0, "Beta(a, a) shape of the phenotypes in [shape_low, shape_high]; 1 = uniform.")
    smpl_beta_std: float = _field(1.0, "SMPL backend: betas ~ N(0, std²) (betas are unit-variance PCA coefficients).")
    bank_size: int = _field(
        16, "Pre-built target bodies K (the identity presets first, then draws from the distribution above); "
        "0 = a fresh identity per sample (only for body models that pose any identity, e.g. 'synthetic').")
    bank_seed: int = _field(0, "Seed of the bank's drawn identities (fixed, so a resumed run gets the same bank).")

    def validate(self) -> None:
        if not 0.0 <= self.shuffle_fraction <= 1.0:
            raise ConfigError(f"target.shuffle_fraction: expected a number in [0, 1], got {self.shuffle_fraction}")
        _choice(self, "gender", ("binary", "continuous"))
        for lo, hi in (("age_low", "age_high"), ("shape_low", "shape_high")):
            a, b = getattr(self, lo), getattr(self, hi)
            if not 0.0 <= a <= b <= 1.0:
                raise ConfigError(f"target.{lo}/{hi}: expected 0 <= {lo} <= {hi} <= 1, got {a}, {b}")
        _positive(self, "shape_beta", "smpl_beta_std")
        if self.bank_size < 0:
            raise ConfigError(f"target.bank_size: expected >= 0, got {self.bank_size}")


@dataclasses.dataclass
class DataConfig:
    """Training clips (seed §4.1)."""

    source: str = _field(
        "deepmimic",
        "'deepmimic' (the vendored DeepMimic clips via humos_sim.data, + AMASS files in ``motions``) or "
        "'synthetic' (procedural walking clips; tests and smoke runs).")
    motions: tuple[str, ...] = _field((), "Extra motion specs for humos_sim.data.load_motion (e.g. AMASS .npz).")
    clip_frames: int = _field(200, "T: frames per training clip (seed §4.1: 200).")
    clip_stride: int = _field(
        0, "Frames between the starts of consecutive clips of one motion (0 = clip_frames, no overlap).")
    fps: float = _field(20.0, "Frame rate of the clips (seed §4.1: 20 fps).")
    mirror: bool = _field(True, "Add left-right mirrored copies (seed §4.1).")
    synthetic_clips: int = _field(8, "Number of procedural clips when source = 'synthetic'.")
    ground: bool = _field(
        True, "Ground each motion on its source body: lowest vertex over the sequence at z = 0 (low mesh; "
              "seed §4.1); not for 'synthetic'.")
    support_filter: bool = _field(
        True, "With ground: drop motions failing the seed's support filter (§4.1: feet > 20 cm above ground "
              "in some frame); of the 20 vendored DeepMimic clips it drops 9 (flips, rolls, get-ups, jump).")

    def validate(self) -> None:
        _choice(self, "source", ("deepmimic", "synthetic"))
        _positive(self, "clip_frames", "fps", "synthetic_clips")
        if self.clip_stride < 0:
            raise ConfigError(f"data.clip_stride: expected >= 0, got {self.clip_stride}")
        if self.clip_frames < 3:
            raise ConfigError(f"data.clip_frames: ZMP needs >= 3 frames, got {self.clip_frames}")


@dataclasses.dataclass
class TrainConfig:
    """Optimisation and run bookkeeping (seed §4.1)."""

    lr: float = _field(1e-5, "AdamW learning rate, fixed (seed §4.1: 1e-5).")
    weight_decay: float = _field(0.01, "AdamW weight decay (torch default 0.01).")
    betas: tuple[float, float] = _field((0.9, 0.999), "AdamW betas (torch defaults).")
    warmup_steps: int = _field(0, "Linear learning-rate warm-up steps, then constant (0 = fixed lr as published).")
    grad_clip: float = _field(0.0, "Clip the global gradient norm to this value (0 = off; not in the seed).")
    batch_size: int = _field(60, "Global batch size, split over DDP ranks (seed §4.1: 60).")
    steps: int = _field(100_000, "Default number of optimisation steps (``--steps`` overrides).")
    checkpoint_every: int = _field(1000, "Write an atomic checkpoint every this many steps (and at the end).")
    keep_checkpoints: int = _field(3, "Checkpoints kept in the run directory (older ones are removed).")
    amp: str = _field("bf16", "Mixed precision for the transformer on CUDA: 'bf16' or 'off' (CPU always float32).")
    log_every: int = _field(1, "Write a metrics row every this many steps.")

    def validate(self) -> None:
        _positive(self, "lr", "batch_size", "steps", "checkpoint_every", "keep_checkpoints", "log_every")
        if self.weight_decay < 0 or self.warmup_steps < 0 or self.grad_clip < 0:
            raise ConfigError("train.weight_decay, train.warmup_steps and train.grad_clip must be >= 0")
        if len(self.betas) != 2 or not all(0.0 <= b < 1.0 for b in self.betas):
            raise ConfigError(f"train.betas: expected two numbers in [0, 1), got {self.betas}")
        _choice(self, "amp", ("bf16", "off"))


@dataclasses.dataclass
class HumosConfig:
    """One HUMOS run: model, losses, target sampling, data and optimisation."""

    name: str = _field("cycle+physics+dyn", "Preset this config was built from, with its modifiers.")
    model: ModelConfig = dataclasses.field(default_factory=ModelConfig, metadata={"doc": "The c-VAE."})
    loss: LossConfig = dataclasses.field(default_factory=LossConfig, metadata={"doc": "Loss weights and variants."})
    target: TargetConfig = dataclasses.field(
        default_factory=TargetConfig, metadata={"doc": "Target identity sampling."})
    data: DataConfig = dataclasses.field(default_factory=DataConfig, metadata={"doc": "Training clips."})
    train: TrainConfig = dataclasses.field(default_factory=TrainConfig, metadata={"doc": "Optimisation."})

    def validate(self) -> "HumosConfig":
        """Check every section; returns self so calls chain."""
        for section in SECTIONS:
            getattr(self, section).validate()
        if self.loss.needs_body and self.loss.body_model == "anny" and self.target.bank_size == 0:
            raise ConfigError("target.bank_size: the anny body model poses a bank of pre-built bodies; "
                              "expected >= 1 (or loss.body_model=synthetic)")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "HumosConfig":
        """Inverse of :meth:`to_dict`; unknown keys are errors."""
        data = dict(data)
        kwargs: dict = {"name": str(data.pop("name", "custom"))}
        for section, section_cls in SECTIONS.items():
            values = dict(data.pop(section, {}))
            names = {f.name for f in dataclasses.fields(section_cls)}
            unknown = set(values) - names
            if unknown:
                raise ConfigError(f"unknown field(s) {sorted(unknown)} in config section {section!r}")
            hints = typing.get_type_hints(section_cls)
            kwargs[section] = section_cls(**{k: _coerce_loaded(hints[k], v) for k, v in values.items()})
        if data:
            raise ConfigError(f"unknown config section(s) {sorted(data)}")
        return cls(**kwargs).validate()

    def with_overrides(self, overrides: typing.Iterable[str]) -> "HumosConfig":
        """A copy with ``KEY=VALUE`` modifiers applied (see the module docstring)."""
        config = HumosConfig.from_dict(self.to_dict())
        applied = []
        for item in overrides:
            key, sep, raw = item.partition("=")
            key = key.strip()
            if not sep or not key:
                raise ConfigError(f"config modifier {item!r}: expected KEY=VALUE (e.g. zmp=humos)")
            path = ALIASES.get(key, key)
            section, dot, field = path.partition(".")
            if not dot or section not in SECTIONS:
                raise ConfigError(
                    f"config modifier {item!r}: unknown key {key!r}; expected section.field "
                    f"(sections {sorted(SECTIONS)}) or one of {sorted(ALIASES)}")
            target = getattr(config, section)
            hints = typing.get_type_hints(type(target))
            if field not in hints:
                names = [f.name for f in dataclasses.fields(target)]
                raise ConfigError(f"config modifier {item!r}: {section} has no field {field!r}; fields: {names}")
            setattr(target, field, _parse_value(path, hints[field], raw.strip()))
            applied.append(f"{key}={raw.strip()}")
        if applied:
            config.name = ",".join([self.name, *applied])
        return config.validate()


SECTIONS: dict[str, type] = {
    "model": ModelConfig, "loss": LossConfig, "target": TargetConfig, "data": DataConfig, "train": TrainConfig,
}
ALIASES: dict[str, str] = {
    "zmp": "loss.zmp", "mesh": "loss.mesh", "lr": "train.lr", "batch": "train.batch_size",
    "frames": "data.clip_frames", "steps": "train.steps",
}
"""Short modifier keys -> dotted config paths."""


def _published() -> HumosConfig:
    return HumosConfig(name="cycle+physics+dyn")


def _cycle() -> HumosConfig:
    cfg = _published()
    cfg.name, cfg.loss.physics, cfg.loss.dyn = "cycle", 0.0, 0.0
    return cfg


def _cycle_physics() -> HumosConfig:
    cfg = _published()
    cfg.name, cfg.loss.dyn = "cycle+physics", 0.0
    return cfg


def _demo_small() -> HumosConfig:
    """All losses; a model small enough to ship (≈1.9 M parameters, ≈7.5 MB float32 weights)
    and the low-resolution mesh so a run of 10 minutes on one GPU makes progress."""
    cfg = _published()
    cfg.name = "demo-small"
    cfg.model.latent_dim, cfg.model.ff_size = 128, 512
    cfg.model.encoder_layers = cfg.model.decoder_layers = 4
    cfg.loss.mesh = "low"
    # The DeepMimic clips last 0.8-4.4 s (~40 s in all): 2 s windows every 0.5 s (78 clips with
    # mirroring, 88 % real frames) instead of the seed's 10 s windows (80 % padding here).
    cfg.data.clip_frames, cfg.data.clip_stride = 40, 10
    # Keep the 9 airborne/floor clips the support filter would drop (20 clips in all): the demo
    # evaluates jumps and kicks; float is not pulled down above SUPPORT_HEIGHT anyway.
    cfg.data.support_filter = False
    # From scratch, the cycle alone sits at the clips' mean pose (cycle loss 0.74 = the mean
    # pose's, for 3 500 steps at lr 1e-4); the auto-encoding term and lr 3e-4 leave it within
    # 100 steps (cycle 0.60 at steps 80-120, cycle + recon only). Not seed eq. 9.
    cfg.loss.recon = 1.0
    # Keeps M̂_A→B moving like M_A (loss.content): without it, 1 100 more CPU steps shrank the
    # retargeted walk's root path from 0.58 to 0.34 m (source 1.22 m); with it, 1.07 m (1.13 m
    # after 2 460 steps: step 4 218, which the shipped asset (step 7 758) continues; README).
    cfg.loss.content = 1.0
    cfg.train.lr = 3e-4
    cfg.train.warmup_steps = 100
    cfg.train.steps = 20_000
    cfg.train.checkpoint_every = 500
    return cfg


def _tiny() -> HumosConfig:
    """Seconds on a CPU: tests and smoke runs; no anny, no data files (synthetic body and clips)."""
    cfg = _published()
    cfg.name = "tiny"
    cfg.model.latent_dim, cfg.model.ff_size, cfg.model.identity_proj_dim = 32, 64, 8
    cfg.model.encoder_layers = cfg.model.decoder_layers = 1
    cfg.model.num_heads = 2
    cfg.model.dropout = 0.0
    cfg.loss.body_model = "synthetic"
    cfg.target.bank_size = 0
    cfg.data.source, cfg.data.clip_frames, cfg.data.synthetic_clips = "synthetic", 16, 4
    cfg.train.lr, cfg.train.batch_size, cfg.train.steps = 3e-3, 4, 50
    cfg.train.checkpoint_every, cfg.train.keep_checkpoints = 10, 100
    return cfg


PRESETS: dict[str, typing.Callable[[], HumosConfig]] = {
    "cycle+physics+dyn": _published,
    "published": _published,
    "cycle": _cycle,
    "cycle+physics": _cycle_physics,
    "demo-small": _demo_small,
    "tiny": _tiny,
}
"""Named configs: the published model (= ``cycle+physics+dyn``), the ablations of seed Tab. 3,
``demo-small`` (the shipped demo checkpoint) and ``tiny`` (tests)."""


def get_config(spec: str, overrides: typing.Iterable[str] = ()) -> HumosConfig:
    """``NAME[,KEY=VALUE...]`` plus extra modifiers -> a validated config.

    ``NAME`` is a preset or a path to a JSON file written by :meth:`HumosConfig.to_dict`.
    """
    head, *mods = [part.strip() for part in str(spec).split(",") if part.strip()] or [""]
    if head in PRESETS:
        base = PRESETS[head]()
    elif head.endswith(".json"):
        import json  # noqa: PLC0415
        from pathlib import Path  # noqa: PLC0415

        path = Path(head)
        if not path.is_file():
            raise ConfigError(f"config file {head!r} does not exist")
        try:
            base = HumosConfig.from_dict(json.loads(path.read_text()))
        except json.JSONDecodeError as exc:
            raise ConfigError(f"config file {head!r} is not valid JSON: {exc}") from None
    else:
        raise ConfigError(f"unknown config {head!r}: expected one of {sorted(PRESETS)} or a .json file")
    return base.with_overrides([*mods, *overrides])


def describe(config: HumosConfig) -> str:
    """Human-readable listing of every field, its value and its documentation."""
    lines = [f"config {config.name}"]
    for section in SECTIONS:
        part = getattr(config, section)
        for f in dataclasses.fields(part):
            lines.append(f"  {section}.{f.name} = {getattr(part, f.name)!r}    # {f.metadata.get('doc', '')}")
    return "\n".join(lines)


# ---- helpers ------------------------------------------------------------------------------
def _positive(obj, *names: str) -> None:
    section = _section_name(obj)
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0 or not math.isfinite(value):
            raise ConfigError(f"{section}.{name}: expected a positive number, got {value!r}")


def _choice(obj, name: str, allowed: tuple[str, ...]) -> None:
    value = getattr(obj, name)
    if value not in allowed:
        raise ConfigError(f"{_section_name(obj)}.{name}: expected one of {list(allowed)}, got {value!r}")


def _section_name(obj) -> str:
    return next((k for k, v in SECTIONS.items() if isinstance(obj, v)), type(obj).__name__)


def _parse_value(path: str, hint, raw: str):
    """Parse a modifier's text by the field's annotated type."""
    try:
        if hint is bool:
            if raw.lower() in ("1", "true", "yes", "on"):
                return True
            if raw.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError(raw)
        if hint is int:
            value = float(raw)
            if not value.is_integer():
                raise ValueError(raw)
            return int(value)
        if hint is float:
            return float(raw)
        if hint is str:
            return raw
        origin = typing.get_origin(hint)
        if origin is tuple:
            args = typing.get_args(hint)
            items = [s.strip() for s in raw.split(";") if s.strip()]
            elem = args[0]
            return tuple(_parse_value(path, elem, s) for s in items)
    except ValueError:
        raise ConfigError(f"config modifier {path}={raw!r}: expected a value of type {_type_name(hint)}") from None
    raise ConfigError(f"config modifier {path}: fields of type {hint} cannot be set from the command line")


def _coerce_loaded(hint, value):
    """JSON has lists where the dataclasses have tuples."""
    if typing.get_origin(hint) is tuple and isinstance(value, list):
        return tuple(value)
    return value


def _type_name(hint) -> str:
    return getattr(hint, "__name__", str(hint))
