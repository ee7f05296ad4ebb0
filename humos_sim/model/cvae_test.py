import pytest
import torch

from humos_sim.model.config import get_config
from humos_sim.model.cvae import HumosCVAE, sinusoidal_encoding


@pytest.fixture()
def model():
    torch.manual_seed(0)
    return HumosCVAE(get_config("tiny").model).eval()


def test_shapes_and_any_length(model):
    x, ident = torch.randn(3, 16, 135), torch.rand(3, 6)
    latent = model.encode(x, ident)
    assert latent.mu.shape == latent.logvar.shape == latent.z.shape == (3, 32)
    assert model.decode(latent.z, ident, 16).shape == (3, 16, 135)
    assert model.decode(latent.z, ident, 37).shape == (3, 37, 135)  # non-autoregressive, any T


def test_mean_encoding_is_deterministic_and_sampling_is_not(model):
    x, ident = torch.randn(2, 16, 135), torch.rand(2, 6)
    a, b = model.encode(x, ident, sample=False), model.encode(x, ident, sample=False)
    assert torch.equal(a.z, a.mu) and torch.equal(a.z, b.z)
    assert not torch.equal(model.encode(x, ident).z, a.mu)


def test_identity_conditions_encoder_and_decoder(model):
    x = torch.randn(1, 16, 135)
    z = torch.randn(1, 32)
    i1, i2 = torch.rand(1, 6), torch.rand(1, 6)
    assert not torch.allclose(model.decode(z, i1, 16), model.decode(z, i2, 16))
    assert not torch.allclose(model.encode(x, i1, sample=False).mu, model.encode(x, i2, sample=False).mu)


def test_cycle_forward_reaches_every_parameter(model):
    model.train()
    out = model(torch.randn(2, 16, 135), torch.rand(2, 6), torch.rand(2, 6))
    (out.motion_aa.sum() + out.motion_ab.sum() + out.latent_a.z.sum() + out.latent_ab.logvar.sum()).backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None or not torch.isfinite(p.grad).all()]
    assert not missing


def test_reconstruction_decodes_z_a_with_the_source_identity(model):
    x, ident_a, ident_b = torch.randn(2, 16, 135), torch.rand(2, 6), torch.rand(2, 6)
    assert model(x, ident_a, ident_b).motion_rec is None
    out = model(x, ident_a, ident_b, reconstruct=True)
    torch.testing.assert_close(out.motion_rec, model.decode(out.latent_a.z, ident_a, 16))
    assert not torch.allclose(out.motion_rec, out.motion_ab)


def test_normalisation_is_in_physical_units(model):
    mean, std = torch.randn(135), torch.rand(135) + 0.5
    x, ident = torch.randn(2, 16, 135), torch.rand(2, 6)
    plain = model.encode((x - mean) / std, ident, sample=False).mu
    model.set_normalization(mean, std)
    assert torch.allclose(model.encode(x, ident, sample=False).mu, plain, atol=1e-5)
    with torch.no_grad():
        model.decoder.output.weight.zero_()
        model.decoder.output.bias.zero_()
    assert torch.allclose(model.decode(torch.randn(1, 32), ident[:1], 4), mean.expand(1, 4, 135))
    state = model.state_dict()
    assert torch.equal(state["feature_mean"], mean) and torch.equal(state["feature_std"], std)


def test_bf16_autocast_keeps_outputs_float32(model):
    x, ident = torch.randn(2, 16, 135), torch.rand(2, 6)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = model(x, ident, ident)
    assert out.motion_ab.dtype == out.motion_aa.dtype == out.latent_a.z.dtype == torch.float32


def test_input_shape_errors(model):
    with pytest.raises(ValueError, match="features"):
        model.encode(torch.randn(2, 16, 10), torch.rand(2, 6))
    with pytest.raises(ValueError, match="identity"):
        model.decode(torch.randn(2, 32), torch.rand(2, 5), 4)


def test_sinusoidal_encoding_values():
    pe = sinusoidal_encoding(5, 8)
    assert torch.allclose(pe[:, 0], torch.sin(torch.arange(5.0)))
    assert torch.allclose(pe[:, 1], torch.cos(torch.arange(5.0)))
    assert torch.allclose(pe[0, 1::2], torch.ones(4))
