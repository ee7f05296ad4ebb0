import dataclasses
import json

import pytest

from humos_sim.errors import InputError
from humos_sim.model.config import (
    PRESETS,
    SECTIONS,
    ConfigError,
    HumosConfig,
    describe,
    get_config,
)
from humos_sim.model.cvae import HumosCVAE, parameter_count
from humos_sim.options import field_docs


def test_every_preset_validates_and_round_trips():
    for name in PRESETS:
        cfg = get_config(name)
        assert HumosConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg


def test_published_defaults_match_the_seed():
    cfg = get_config("published")
    m, loss, train = cfg.model, cfg.loss, cfg.train
    assert (m.encoder_layers, m.decoder_layers, m.num_heads, m.ff_size) == (6, 6, 4, 1024)
    assert (m.dropout, m.activation, m.latent_dim, m.identity_proj_dim) == (0.1, "gelu", 256, 64)
    assert (m.feature_dim, m.identity_dim, m.num_joints) == (135, 6, 22)
    assert (loss.cycle, loss.physics, loss.dyn, loss.kl, loss.latent) == (1.0, 1.0, 1e-4, 1e-5, 1e-2)
    assert (train.lr, train.batch_size, cfg.data.clip_frames, cfg.data.fps) == (1e-5, 60, 200, 20.0)


def test_ablations_switch_off_terms():
    assert get_config("cycle").loss.physics == 0 and get_config("cycle").loss.dyn == 0
    assert get_config("cycle+physics").loss.physics == 1 and get_config("cycle+physics").loss.dyn == 0
    assert get_config("cycle+physics+dyn") == get_config("published")


def test_modifiers_comma_and_set_forms_agree():
    a = get_config("cycle+physics+dyn,zmp=humos,mesh=low")
    b = get_config("cycle+physics+dyn", ["zmp=humos", "mesh=low"])
    assert a == b
    assert (a.loss.zmp, a.loss.mesh) == ("humos", "low")
    assert a.name == "cycle+physics+dyn,zmp=humos,mesh=low"


def test_dotted_overrides_parse_by_type():
    cfg = get_config("tiny", ["model.latent_dim=64", "train.betas=0.8;0.95", "data.mirror=false", "lr=1e-4"])
    assert cfg.model.latent_dim == 64 and cfg.train.betas == (0.8, 0.95)
    assert cfg.data.mirror is False and cfg.train.lr == 1e-4


@pytest.mark.parametrize("spec, mods", [
    ("nope", []), ("tiny", ["zmp=sideways"]), ("tiny", ["model.latent_dim=2.5"]), ("tiny", ["nofield=1"]),
    ("tiny", ["model.bogus=1"]), ("tiny", ["noequals"]), ("tiny", ["model.num_heads=5"]),
    ("tiny", ["loss.dyn=-1"]), ("tiny", ["loss.pos_beta=0"]), ("tiny", ["target.age_low=0.9"]),
    ("cycle+physics", ["target.bank_size=0"]),
])
def test_bad_configs_raise_input_errors_naming_the_field(spec, mods):
    with pytest.raises(ConfigError) as err:
        get_config(spec, mods)
    assert isinstance(err.value, InputError)
    assert str(err.value)


def test_config_json_file(tmp_path):
    path = tmp_path / "c.json"
    path.write_text(json.dumps(get_config("tiny", ["model.latent_dim=16"]).to_dict()))
    assert get_config(str(path)).model.latent_dim == 16
    with pytest.raises(ConfigError):
        get_config(str(tmp_path / "missing.json"))


def test_every_field_is_documented():
    for section in (HumosConfig, *SECTIONS.values()):
        docs = field_docs(section)
        for f in dataclasses.fields(section):
            assert docs.get(f.name), f"{section.__name__}.{f.name} has no doc"
    text = describe(get_config("tiny"))
    assert "model.latent_dim = 32    # Latent size d" in text and "loss.zmp = 'standard'" in text


def test_configs_are_frozen_and_presets_do_not_share_state():
    cfg = get_config("tiny")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.model.latent_dim = 8  # type: ignore[misc]
    assert get_config("published").model.latent_dim == 256 and cfg.model.latent_dim == 32


def test_demo_small_fits_the_repository_limit():
    # our choice: the shipped checkpoint stays a small repository file, <= 20 MB of float32 weights
    n = parameter_count(HumosCVAE(get_config("demo-small").model))
    assert n * 4 < 20e6
