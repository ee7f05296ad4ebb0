"""Acceptance of the body model and the mass model."""

import numpy as np
import torch
import trimesh

from eval.metrics import foot_skating
from humos_sim.body import PRESETS, load_body
from humos_sim.body.model import Body
from humos_sim.skeleton import JOINT_INDEX, JOINT_NAMES, MIRROR

# de Leva (1996), J. Biomech. 29(9), Table 4: segment mass fractions (%), male / female.
DE_LEVA = {
    "thigh": (14.16, 14.78), "shank": (4.33, 4.81), "trunk": (43.46, 42.57), "head_neck": (6.94, 6.68),
}
TOLERANCE_POINTS = 5.0  # our acceptance bound, "within a few points"; skinning puts the buttocks in the pelvis


def _frac(body, names):
    return 100.0 * sum(float(body.segment_mass[JOINT_INDEX[n]]) for n in names) / body.total_mass


def test_mesh_watertight_and_voxel_volume(adult_male_body):
    b = adult_male_body
    mesh = trimesh.Trimesh(b.rest_vertices.numpy(), b.faces.numpy(), process=False)
    assert mesh.is_watertight
    assert abs(b.volume / mesh.volume - 1.0) < 0.005


def test_mass_distributions_sum_to_total(adult_male_body, adult_male_body_low):
    for b in (adult_male_body, adult_male_body_low):
        m = b.total_mass
        assert abs(float(b.vertex_masses.sum()) - m) / m < 1e-9
        assert abs(float(b.mass_point_masses.sum()) - m) / m < 1e-9
        per_seg = torch.zeros(22, dtype=torch.float64).index_add_(0, b.vertex_segment, b.vertex_masses)
        assert torch.allclose(per_seg, b.segment_mass, rtol=1e-9, atol=0)


def test_six_points_reproduce_each_segment(adult_male_body):
    b = adult_male_body
    pts, m = b.mass_point_rest, b.mass_point_masses
    assert torch.allclose(m.sum(1), b.segment_mass, rtol=1e-9, atol=0)
    com = (pts * m[..., None]).sum(1) / m.sum(1, keepdim=True)
    assert (com - b.segment_com).abs().max() < 1e-9 * b.segment_com.abs().max()
    r = pts - b.segment_com[:, None]
    second = torch.einsum("nk,nka,nkb->nab", m, r, r)
    inertia = torch.diagonal(second, dim1=1, dim2=2).sum(-1)[:, None, None] * torch.eye(3, dtype=m.dtype) - second
    scale = b.segment_inertia.abs().amax((1, 2), keepdim=True)
    assert ((inertia - b.segment_inertia).abs() / scale).max() < 1e-9


def test_adult_presets_realistic_and_de_leva(adult_male_body):
    for name in PRESETS:
        b = adult_male_body if name == "adult-male" else load_body(name)
        assert 1.60 <= b.height <= 1.95, (name, b.height)
        assert 50.0 <= b.total_mass <= 100.0, (name, b.total_mass)
        female = b.identity.values["gender"] > 0.5
        got = {
            "thigh": _frac(b, ["l_hip"]),
            "shank": _frac(b, ["l_knee"]),
            "trunk": _frac(b, ["pelvis", "spine1", "spine2", "spine3", "l_collar", "r_collar"]),
            "head_neck": _frac(b, ["neck", "head"]),
        }
        for seg, ref in DE_LEVA.items():
            assert abs(got[seg] - ref[int(female)]) < TOLERANCE_POINTS, (name, seg, got[seg])


def test_tpose_and_symmetry(adult_male_body):
    j = adult_male_body.rest_joints
    for side in ("l", "r"):
        assert abs(float(j[JOINT_INDEX[f"{side}_wrist"], 2] - j[JOINT_INDEX[f"{side}_shoulder"], 2])) < 0.03
    assert j[JOINT_INDEX["l_wrist"], 0] > 0.5 and j[JOINT_INDEX["r_wrist"], 0] < -0.5  # left = +x
    mirrored = j[list(MIRROR)] * torch.tensor([-1.0, 1.0, 1.0], dtype=j.dtype)
    assert (mirrored - j).abs().max() < 0.005
    assert float(adult_male_body.rest_vertices[:, 2].min()) == 0.0


def test_knee_flexion_moves_ankle_backwards(adult_male_body):
    b = adult_male_body
    tr, rot = b.rest_pose(1)
    angle = 0.6
    c, s = np.cos(angle), np.sin(angle)
    rot[0, JOINT_INDEX["l_knee"]] = torch.tensor([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=rot.dtype)
    posed = b.pose(tr, rot)
    ankle = JOINT_INDEX["l_ankle"]
    # the body faces -Y, so backwards is +Y
    assert posed.joints[0, ankle, 1] - b.rest_joints[ankle, 1] > 0.2
    assert posed.joints[0, ankle, 2] > b.rest_joints[ankle, 2]


def test_pose_rest_roundtrip_and_rigid_motion(adult_male_body):
    b = adult_male_body
    tr, rot = b.rest_pose(2)
    posed = b.pose(tr, rot)
    assert (posed.vertices - b.rest_vertices).abs().max() < 1e-12
    # a global rotation + translation moves every vertex rigidly
    th = 0.7
    rz = torch.tensor([[np.cos(th), -np.sin(th), 0], [np.sin(th), np.cos(th), 0], [0, 0, 1]], dtype=rot.dtype)
    rot[:, 0] = rz
    shift = torch.tensor([0.3, -0.2, 0.1], dtype=rot.dtype)
    posed = b.pose(tr + shift, rot)
    expect = (b.rest_vertices - b.rest_joints[0]) @ rz.T + b.rest_joints[0] + shift
    assert (posed.vertices[1] - expect).abs().max() < 1e-12
    mp = b.posed_mass_points(posed)[1].reshape(22, 6, 3)
    expect_mp = (b.mass_point_rest - b.rest_joints[0]) @ rz.T + b.rest_joints[0] + shift
    assert (mp - expect_mp).abs().max() < 1e-12


def test_pose_gradcheck(adult_male_body):
    """Posing is differentiable in the rotations and the translation (float64 gradcheck)."""
    b = adult_male_body
    small = Body(**{**b.__dict__, "rest_vertices": b.rest_vertices[::1500], "skin_weights": b.skin_weights[::1500]})
    gen = torch.Generator().manual_seed(0)
    tr = torch.randn(2, 3, dtype=torch.float64, generator=gen, requires_grad=True)
    rot = torch.linalg.matrix_exp(torch.cross(torch.randn(2, 22, 3, 3, dtype=torch.float64, generator=gen),
                                              torch.eye(3, dtype=torch.float64).expand(2, 22, 3, 3), dim=-1) * 0.3)
    rot.requires_grad_(True)
    assert torch.autograd.gradcheck(lambda t, r: small.pose(t, r).vertices, (tr, rot))


def test_low_resolution_shares_the_mass_model(adult_male_body, adult_male_body_low):
    hi, lo = adult_male_body, adult_male_body_low
    assert lo.num_vertices == 1229 and hi.num_vertices == 13718
    assert torch.equal(lo.segment_mass, hi.segment_mass) and torch.equal(lo.rest_joints, hi.rest_joints)
    assert abs(float(lo.rest_vertices[:, 2].max()) - hi.height) < 0.02


def test_joint_names_order():
    assert JOINT_NAMES[0] == "pelvis" and len(JOINT_NAMES) == 22


def test_legs_vertical_and_foot_contact_relative_to_rest(adult_male_body):
    """The rest legs are vertical (hip over ankle), and the foot joints count as touching the
    ground at their rest height but not 2 cm higher (eval.metrics, physics.slide)."""
    j = adult_male_body.rest_joints
    for side in ("l", "r"):
        hip, ankle = j[JOINT_INDEX[f"{side}_hip"]], j[JOINT_INDEX[f"{side}_ankle"]]
        assert abs(float(hip[0] - ankle[0])) < 1e-6
    heights = adult_male_body.foot_contact_heights().numpy()
    still = np.repeat(j.numpy()[None], 3, 0)
    sliding = still.copy()
    sliding[:, :, 0] += np.arange(3)[:, None] * 0.01  # 1 cm per frame
    assert foot_skating(sliding, 30.0, contact_height=heights).all()
    assert not foot_skating(still, 30.0, contact_height=heights).any()
    lifted = sliding.copy()
    lifted[..., 2] += 0.02
    assert not foot_skating(lifted, 30.0, contact_height=heights).any()
