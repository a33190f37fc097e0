import json
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from fold_warp.assets.build import stale_assets
from fold_warp.assets.hands import HANDS
from fold_warp.assets.objects import OBJECTS
from fold_warp.cli import REPO_ASSETS, main
from fold_warp.errors import AssetError
from fold_warp.sim.scene import MAX_DOF, TIMESTEP, build_scene

from test_hands import COUNTS


@pytest.mark.parametrize("hand", sorted(HANDS))
@pytest.mark.parametrize("obj", sorted(OBJECTS))
def test_every_hand_object_scene_compiles(hand, obj):
    sc = build_scene(hand, obj, n_anchors=32)
    m = sc.model
    n_finger = COUNTS[hand][1]
    assert m.nv == 2 * (6 + n_finger) + 7 <= MAX_DOF
    assert m.nu == 2 * (6 + COUNTS[hand][0])
    assert abs(m.opt.timestep - TIMESTEP) < 1e-15 and abs(TIMESTEP - 1 / 120) < 1e-15
    d = mujoco.MjData(m)
    d.qpos[:] = sc.home_qpos
    mujoco.mj_forward(m, d)
    # the home pose: object resting on the table, hands clear of everything
    for c in d.contact[: d.ncon]:
        bodies = {m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]}
        assert bodies <= {0, sc.obj_bodies["bottom"], sc.obj_bodies["top"]}, "hands touch something at home"
    z = d.xpos[sc.obj_bodies["bottom"]][2]
    assert abs(z - sc.obj.rest_height() - 1e-3) < 1e-9


def test_contact_filtering(allegro_box):
    sc = allegro_box
    m = sc.model
    hand_geoms = np.concatenate([h.geoms for h in sc.hands.values()])
    obj_geoms = [g for g in range(m.ngeom) if m.geom_bodyid[g] in sc.obj_bodies.values()]

    def collide(a, b):
        return bool(m.geom_contype[a] & m.geom_conaffinity[b]) or bool(m.geom_contype[b] & m.geom_conaffinity[a])

    assert not any(collide(a, b) for a in hand_geoms for b in hand_geoms)
    assert all(collide(a, b) for a in hand_geoms for b in obj_geoms)
    table = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")
    assert all(collide(table, g) for g in obj_geoms) and all(m.geom_condim[g] >= 3 for g in obj_geoms)
    assert len(sc.hands["left"].geoms) == len(sc.hands["right"].geoms) > 5


def test_committed_assets_are_up_to_date():
    assert stale_assets(REPO_ASSETS) == [], "run `fold-warp assets build`"


def test_scene_info_and_export_cli(tmp_path, capsys):
    assert main(["scene", "info", "--hand", "schunk", "--object", "mixer", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["nv"] == 59 and info["nu"] == 30 and info["anchors"] == 256
    for key in ("nq", "nbody", "ngeom"):
        assert info[key] > 0
    assert info["hands"]["right"]["nu"] == 15 and info["hands"]["left"]["n_finger_joints"] == 20
    assert len(info["hands"]["right"]["fingertips"]) == 5
    out = tmp_path / "scene.xml"
    assert main(["scene", "export", "--hand", "inspire", "--object", "box", "--out", str(out)]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))  # self-contained: reloads on its own
    ref = build_scene("inspire", "box").model
    assert (m.nq, m.nv, m.nu, m.ngeom, m.neq) == (ref.nq, ref.nv, ref.nu, ref.ngeom, ref.neq)
    np.testing.assert_allclose(m.jnt_range, ref.jnt_range, rtol=1e-5)  # XML keeps 6 digits
    np.testing.assert_allclose(m.body_mass, ref.body_mass, rtol=1e-5)


def test_cli_bad_input_is_one_clear_line():
    r = subprocess.run([sys.executable, "-m", "fold_warp.cli", "scene", "info", "--hand", "nope"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert "error: unknown hand 'nope'" in r.stderr and "Traceback" not in r.stderr


def test_user_hand_needs_both_files():
    with pytest.raises(AssetError, match="both --hand-mjcf"):
        build_scene("allegro", "box", hand_mjcf="x.xml")
