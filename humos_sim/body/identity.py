"""Identity: a validated, backend-tagged description of one person's body."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

from humos_sim.errors import InputError
from humos_sim.io import read_json

ANNY_FIELDS: tuple[str, ...] = ("gender", "age", "muscle", "weight", "height", "proportions")
ADULT_AGE = 2.0 / 3.0  # anny: age 2/3 is a young adult, 0.5 an adolescent (docs/design.md)
SMPL_GENDERS = ("neutral", "male", "female")

# Named presets of realistic adults (anny phenotypes, each in [0, 1]; gender 0 = male).
# Heights were calibrated against the built meshes (top of head, T-pose): anny's height
# phenotype spans ~1.1 m over [0, 1], and 0.5 gives a 1.91 m man, so adult presets sit
# lower; figures per preset are printed by `humos-sim body --identity NAME`.
PRESETS: dict[str, dict[str, float]] = {
    "adult-male": dict(gender=0.0, age=ADULT_AGE, muscle=0.5, weight=0.5, height=0.38, proportions=0.5),
    "adult-female": dict(gender=1.0, age=ADULT_AGE, muscle=0.5, weight=0.7, height=0.39, proportions=0.5),
    "tall-male": dict(gender=0.0, age=ADULT_AGE, muscle=0.5, weight=0.5, height=0.5, proportions=0.5),
    "short-female": dict(gender=1.0, age=ADULT_AGE, muscle=0.5, weight=0.9, height=0.35, proportions=0.5),
    "heavy-male": dict(gender=0.0, age=ADULT_AGE, muscle=0.7, weight=1.0, height=0.38, proportions=0.5),
    "light-female": dict(gender=1.0, age=ADULT_AGE, muscle=0.4, weight=0.35, height=0.42, proportions=0.5),
    "short-heavy-male": dict(gender=0.0, age=ADULT_AGE, muscle=0.6, weight=0.9, height=0.27, proportions=0.5),
    "tall-light-female": dict(gender=1.0, age=ADULT_AGE, muscle=0.4, weight=0.3, height=0.5, proportions=0.5),
}


class IdentityError(InputError):
    """Bad identity input; the message names the field and the expected form."""


@dataclasses.dataclass(frozen=True)
class Identity:
    """One person: ``backend`` is ``"anny"`` (six phenotypes in [0, 1]) or ``"smpl"``
    (``betas`` and ``gender``, user-supplied SMPL model files)."""

    backend: str = "anny"
    phenotypes: tuple[tuple[str, float], ...] = ()
    """anny: (name, value) pairs in ``ANNY_FIELDS`` order."""
    betas: tuple[float, ...] = ()
    """smpl: shape coefficients."""
    gender: str = "neutral"
    """smpl: one of ``SMPL_GENDERS``."""
    name: str = ""
    """Preset name or free label (not part of the identity's key)."""

    def __post_init__(self) -> None:
        if self.backend == "anny":
            got = dict(self.phenotypes)
            if tuple(got) != ANNY_FIELDS:
                raise IdentityError(
                    f"anny identity needs exactly the fields {list(ANNY_FIELDS)}, got {list(got)}"
                )
            for key, value in got.items():
                _check_unit(key, value)
        elif self.backend == "smpl":
            if self.gender not in SMPL_GENDERS:
                raise IdentityError(f"field 'gender': expected one of {SMPL_GENDERS}, got {self.gender!r}")
            for i, b in enumerate(self.betas):
                if not math.isfinite(b):
                    raise IdentityError(f"field 'betas[{i}]': expected a finite number, got {b!r}")
        else:
            raise IdentityError(f"field 'backend': expected 'anny' or 'smpl', got {self.backend!r}")

    # ---- constructors -------------------------------------------------------------------
    @classmethod
    def anny(cls, name: str = "", **values: float) -> "Identity":
        """An anny identity; missing phenotypes take the adult-male preset's value."""
        unknown = set(values) - set(ANNY_FIELDS)
        if unknown:
            raise IdentityError(
                f"unknown field(s) {sorted(unknown)}: expected some of {list(ANNY_FIELDS)}"
            )
        full = {**PRESETS["adult-male"], **values}
        return cls(
            backend="anny",
            phenotypes=tuple((k, float(_as_number(k, full[k]))) for k in ANNY_FIELDS),
            name=name,
        )

    @classmethod
    def preset(cls, name: str) -> "Identity":
        if name not in PRESETS:
            raise IdentityError(f"unknown identity preset {name!r}: expected one of {sorted(PRESETS)}")
        return cls.anny(name=name, **PRESETS[name])

    @classmethod
    def from_dict(cls, data: dict) -> "Identity":
        if not isinstance(data, dict):
            raise IdentityError(f"identity JSON must be an object, got {type(data).__name__}")
        data = dict(data)
        backend = data.pop("backend", "anny")
        name = str(data.pop("name", ""))
        if backend == "smpl":
            betas = data.pop("betas", [])
            gender = data.pop("gender", "neutral")
            if data:
                raise IdentityError(f"unknown field(s) {sorted(data)} for an smpl identity")
            if not isinstance(betas, (list, tuple)):
                raise IdentityError("field 'betas': expected a list of numbers")
            return cls(backend="smpl", betas=tuple(float(_as_number("betas", b)) for b in betas),
                       gender=gender, name=name)
        if backend != "anny":
            raise IdentityError(f"field 'backend': expected 'anny' or 'smpl', got {backend!r}")
        return cls.anny(name=name, **data)

    @classmethod
    def parse(cls, spec: "str | Path | Identity") -> "Identity":
        """``PRESET``, ``key=value,...`` (anny phenotypes) or a path to a JSON file."""
        if isinstance(spec, Identity):
            return spec
        text = str(spec).strip()
        if text in PRESETS:
            return cls.preset(text)
        if text.endswith(".json") or Path(text).is_file():
            return cls.from_dict(read_json(text, "identity file", IdentityError))
        if "=" in text:
            values: dict[str, float] = {}
            for item in text.split(","):
                key, sep, value = item.partition("=")
                key = key.strip()
                if not sep:
                    raise IdentityError(f"identity item {item!r}: expected key=value")
                if key not in ANNY_FIELDS:
                    raise IdentityError(f"unknown field {key!r}: expected one of {list(ANNY_FIELDS)}")
                try:
                    values[key] = float(value)
                except ValueError:
                    raise IdentityError(f"field {key!r}: expected a number in [0, 1], got {value!r}") from None
            return cls.anny(name=text, **values)
        raise IdentityError(
            f"identity {text!r}: expected a preset ({', '.join(sorted(PRESETS))}), "
            "key=value pairs (gender=0,age=0.667,...) or a JSON file"
        )

    # ---- views ----------------------------------------------------------------------------
    @property
    def values(self) -> dict[str, float]:
        return dict(self.phenotypes)

    def vector(self) -> list[float]:
        """Network conditioning vector: anny phenotypes, or SMPL betas + gender one-hot."""
        if self.backend == "anny":
            return [v for _, v in self.phenotypes]
        return list(self.betas) + [float(self.gender == g) for g in SMPL_GENDERS]

    def to_dict(self) -> dict:
        if self.backend == "anny":
            return {"backend": "anny", "name": self.name, **self.values}
        return {"backend": "smpl", "name": self.name, "betas": list(self.betas), "gender": self.gender}

    def key(self) -> str:
        """Stable hash of what defines the body (not the name): cache key."""
        payload = {k: v for k, v in self.to_dict().items() if k != "name"}
        return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]

    @property
    def label(self) -> str:
        return self.name or self.key()


def _as_number(key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise IdentityError(f"field {key!r}: expected a number, got {value!r}")
    return float(value)


def _check_unit(key: str, value: float) -> None:
    if not math.isfinite(value) or not 0.0 <= value <= 1.0:
        raise IdentityError(f"field {key!r}: expected a number in [0, 1], got {value!r}")
