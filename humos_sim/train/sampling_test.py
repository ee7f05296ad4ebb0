import numpy as np
import pytest
import torch

from humos_sim.body.identity import ANNY_FIELDS
from humos_sim.model.config import TargetConfig
from humos_sim.train.ddp import DistInfo, shard
from humos_sim.train.sampling import (
    ClipOrder,
    TargetSampler,
    sample_anny_adults,
    sample_smpl_identities,
    step_generator,
)


def test_clip_order_covers_each_epoch_and_resumes_exactly():
    order = ClipOrder(10, seed=3)
    first = np.concatenate([order.next_batch(4) for _ in range(5)])  # 20 = two epochs
    assert sorted(first[:10]) == list(range(10)) and sorted(first[10:]) == list(range(10))
    saved = order.state_dict()
    expected = [order.next_batch(3) for _ in range(4)]
    resumed = ClipOrder(10, seed=0)
    resumed.load_state_dict(saved)
    assert all(np.array_equal(a, resumed.next_batch(3)) for a in expected)


def test_batch_larger_than_the_dataset():
    order = ClipOrder(1)
    assert list(order.next_batch(5)) == [0] * 5 and order.epoch == 5


def test_clip_order_rejects_another_dataset():
    with pytest.raises(ValueError, match="changed"):
        ClipOrder(5).load_state_dict(ClipOrder(6).state_dict())


def test_shards_partition_the_global_batch():
    parts = [np.arange(12)[shard(12, DistInfo(rank=r, world_size=3))] for r in range(3)]
    assert sorted(np.concatenate(parts)) == list(range(12)) and all(len(p) == 4 for p in parts)
    with pytest.raises(ValueError):
        shard(2, DistInfo(rank=0, world_size=3))


def test_step_generator_depends_only_on_seed_and_step():
    a = torch.rand(3, generator=step_generator(1, 5))
    assert torch.equal(a, torch.rand(3, generator=step_generator(1, 5)))
    assert not torch.equal(a, torch.rand(3, generator=step_generator(1, 6)))
    assert not torch.equal(a, torch.rand(3, generator=step_generator(2, 5)))


@pytest.mark.parametrize("gender, beta", [("binary", 1.0), ("continuous", 2.0)])
def test_adult_phenotypes_stay_in_their_ranges(gender, beta):
    cfg = TargetConfig(gender=gender, shape_beta=beta)
    v = sample_anny_adults(2000, cfg, torch.Generator().manual_seed(0))
    g, age = v[:, ANNY_FIELDS.index("gender")], v[:, ANNY_FIELDS.index("age")]
    if gender == "binary":
        assert set(g.tolist()) == {0.0, 1.0}
    assert 0.6 <= age.min() and age.max() <= 0.75
    rest = v[:, 2:]
    assert 0.1 <= rest.min() and rest.max() <= 0.9 and abs(rest.mean() - 0.5) < 0.02


def test_smpl_identities_are_betas_and_a_gender():
    v = sample_smpl_identities(100, 10, TargetConfig(), torch.Generator().manual_seed(0))
    assert v.shape == (100, 13)
    assert torch.all(v[:, 10] == 0) and torch.all(v[:, 11] + v[:, 12] == 1)


def test_target_sampler_modes():
    sources = torch.full((8, 6), 0.5, dtype=torch.float64)
    all_shuffled = TargetSampler(TargetConfig(shuffle_fraction=1.0), 6).sample(sources, step_generator(0, 0))
    assert torch.equal(all_shuffled.vectors, sources) and all_shuffled.index is None
    drawn = TargetSampler(TargetConfig(shuffle_fraction=0.0), 6).sample(sources, step_generator(0, 0))
    assert not torch.any(torch.all(drawn.vectors == 0.5, dim=1))
    bank = torch.rand(3, 6, dtype=torch.float64)
    banked = TargetSampler(TargetConfig(), 6, bank=bank).sample(sources, step_generator(0, 0))
    assert banked.index.shape == (8,) and torch.equal(banked.vectors, bank[banked.index])
