import mujoco
import numpy as np
import pytest

from fold_warp.assets.objects import OBJECTS, PART_BOTTOM, PART_TOP, AssetError, Primitive, get_object
from fold_warp.geometry import axis_angle_quat, quat_mul


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_anchors_on_outer_surface_with_inward_normals(name):
    obj = get_object(name)
    a = obj.sample_anchors(256, seed=3)
    assert a.pos.shape == (256, 3) and a.normal.shape == (256, 3) and a.part.shape == (256,)
    assert set(np.unique(a.part)) <= {PART_TOP, PART_BOTTOM}
    np.testing.assert_allclose(np.linalg.norm(a.normal, axis=1), 1.0, atol=1e-12)
    for part in (PART_TOP, PART_BOTTOM):
        sel = a.part == part
        p, n = a.pos[sel], a.normal[sel]
        assert sel.sum() > 0
        assert np.abs(obj.part_sdf(p, part)).max() < 1e-4  # on the part's outer surface
        assert (obj.part_sdf(p + 5e-4 * n, part) < 0).all()  # normals point inward
        assert (obj.part_sdf(p - 5e-4 * n, part) > 0).all()


def test_anchor_sampling_deterministic_and_area_weighted():
    obj = get_object("laptop")  # one box per part: exact area ratio
    a1, a2, a3 = obj.sample_anchors(4000, 1), obj.sample_anchors(4000, 1), obj.sample_anchors(4000, 2)
    np.testing.assert_array_equal(a1.pos, a2.pos)
    assert not np.allclose(a1.pos, a3.pos)
    at, ab = obj.top[0].area, obj.bottom[0].area
    frac = (a1.part == PART_TOP).mean()
    expect = at / (at + ab)
    assert abs(frac - expect) < 4 * np.sqrt(expect * (1 - expect) / 4000)


def test_primitive_sdf_analytic():
    b = Primitive("box", (0.1, 0.2, 0.3), (1.0, 0.0, 0.0))
    np.testing.assert_allclose(b.sdf(np.array([[1.0, 0.0, 0.0], [1.5, 0.0, 0.0], [1.0, 0.2, 0.0]])),
                               [-0.1, 0.4, 0.0], atol=1e-12)
    c = Primitive("cylinder", (0.05, 0.1))
    np.testing.assert_allclose(c.sdf(np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.0], [0.0, 0.0, 0.15]])),
                               [-0.05, 0.03, 0.05], atol=1e-12)
    with pytest.raises(AssetError, match="cylinder size"):
        Primitive("cylinder", (0.1, -1.0))


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_object_mjcf_hinge_is_arctic_convention(name):
    obj = get_object(name)
    m = obj.build_spec().compile()
    d = mujoco.MjData(m)
    assert m.nq == 8 and m.nv == 7  # free root + hinge
    top = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "top")
    np.testing.assert_allclose(m.body_subtreemass[1], obj.mass_bottom + obj.mass_top, rtol=1e-9)
    np.testing.assert_allclose(m.body_mass[top], obj.mass_top, rtol=1e-9)
    lo, hi = obj.alpha_range
    assert lo == 0.0 and 0.5 < hi <= np.pi
    np.testing.assert_allclose(m.jnt_range[1], obj.alpha_range)  # radians, not degrees
    alpha = 0.7 * hi
    d.qpos[3:7] = axis_angle_quat([0.3, -0.5, 0.8], 1.1)
    d.qpos[7] = alpha
    mujoco.mj_kinematics(m, d)
    # top orientation = root orientation * R_z(-alpha), about the object-frame origin
    want = quat_mul(d.qpos[3:7], axis_angle_quat([0, 0, -1], alpha))
    got = d.xquat[top]
    assert min(np.abs(got - want).max(), np.abs(got + want).max()) < 1e-9
    np.testing.assert_allclose(d.xpos[top], d.xpos[1], atol=1e-12)


def test_unknown_object_is_clear():
    with pytest.raises(AssetError, match="unknown object 'teapot'.*box"):
        get_object("teapot")
