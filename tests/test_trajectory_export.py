"""`fold-warp export-trajectory`: robot files from an evaluated run (finger targets in the hand's own
actuator order, wrist poses in a base frame, resampling, limit margins), the round trip (the exported
files drive the simulation and reproduce the evaluation rollout), arm reachability with a small arm
MJCF built here, and the one-line errors."""

import csv
import json

import numpy as np
import pytest

STEPS = 20

ARM_XML = """
<mujoco model="test_arm">
  <compiler angle="radian"/>
  <worldbody>
    <geom type="cylinder" size="0.06 0.05" pos="0 0 0.05"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1" range="-3.1 3.1"/>
      <geom type="capsule" size="0.04" fromto="0 0 0 0 0 0.1" mass="2"/>
      <body name="l2" pos="0 0 0.1">
        <joint name="j2" axis="0 1 0" range="-2.5 2.5"/>
        <geom type="capsule" size="0.035" fromto="0 0 0 0 0 0.3" mass="2"/>
        <body name="l3" pos="0 0 0.3">
          <joint name="j3" axis="0 1 0" range="-2.8 2.8"/>
          <geom type="capsule" size="0.03" fromto="0 0 0 0 0 0.3" mass="1.5"/>
          <body name="l4" pos="0 0 0.3">
            <joint name="j4" axis="0 0 1" range="-3.1 3.1"/>
            <geom type="sphere" size="0.03" mass="0.5"/>
            <body name="l5">
              <joint name="j5" axis="0 1 0" range="-2.5 2.5"/>
              <geom type="capsule" size="0.025" fromto="0 0 0 0 0 0.05" mass="0.4"/>
              <body name="l6" pos="0 0 0.05">
                <joint name="j6" axis="0 0 1" range="-3.1 3.1"/>
                <geom type="cylinder" size="0.03 0.01" pos="0 0 0.04" mass="0.2"/>
                <site name="flange" pos="0 0 0.05"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def run(synth_root, tmp_path_factory):
    """A tiny residual run (its imitator 1 epoch, the residual as created, an untrained encoder) and
    its evaluation over STEPS control steps."""
    import torch

    from fold_warp.eval.evaluate import evaluate
    from fold_warp.field.encoder import FieldEncoder
    from fold_warp.train import TrainConfig, train

    base = tmp_path_factory.mktemp("trajruns")
    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.horizon": 4, "ppo.minibatch": 16, "ppo.mini_epochs": 1,
                         "ppo.hidden": [32, 32], "checkpoint_every": 1, "bc_warmstart_steps": 50})
    train("imitator", TrainConfig(run_dir=str(base / "imitator"), epochs=1, **kw), progress=False)
    torch.manual_seed(0)
    (base / "encoder").mkdir()
    enc = FieldEncoder(128, force_scale=10.0)
    torch.save({"model": enc.state_dict(), "latent_dim": 128, "force_scale": 10.0}, base / "encoder" / "encoder.pt")
    train("residual", TrainConfig(run_dir=str(base / "residual"), epochs=0, **kw), progress=False)
    evaluate(base / "residual", episodes=1, device="cpu", steps=STEPS, replay=False)
    return base / "residual"


@pytest.fixture(scope="module")
def scene(run):
    import yaml

    from fold_warp.rl.setup import TrainConfig, setup_run

    cfg = yaml.safe_load((run / "config.yaml").read_text())
    return setup_run(TrainConfig(**cfg["train"]), cfg["stage"])


BASE = {"left": [-0.5, 0.1, 0.05, np.cos(0.3), 0.0, 0.0, np.sin(0.3)],
        "right": [0.6, -0.1, 0.0, np.cos(-0.4), 0.0, np.sin(-0.4), 0.0]}


def _base_args():
    return [f"{s}=" + ",".join(f"{x:.12g}" for x in v) for s, v in BASE.items()]


def test_export_files_targets_frames_and_margins(run, scene, tmp_path):
    import mujoco

    from fold_warp.export.trajectory import export_trajectory, hand_layout
    from fold_warp.geometry import quat_mul, quat_to_mat

    sc, clip, ref = scene
    m = sc.model
    rec = np.load(run / "eval_frames.npz")
    assert rec["ctrl"].shape == (1, STEPS, m.nu)  # evaluate records the actuator targets
    out = tmp_path / "traj"
    res = export_trajectory(run, out, base_frame=_base_args())
    assert res["frames"] == STEPS + 1 and res["rate_hz"] == 60.0
    for f in ("trajectory.npz", "metadata.json", "report.json", "left.csv", "right.csv"):
        assert (out / f).is_file()
    z = np.load(out / "trajectory.npz")
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["source"]["stage"] == "residual" and meta["source"]["policy"].endswith("policy.pt")
    assert meta["units"]["position"] == "m" and meta["rate_hz"] == 60.0
    np.testing.assert_allclose(z["t"], np.arange(STEPS + 1) / 60.0)
    ctrl = np.concatenate([ref.ctrl[:1], rec["ctrl"][0]])
    for side in ("left", "right"):
        L = hand_layout(sc, side)
        h = sc.hands[side]
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, int(a)) for a in sorted(h.finger_act)]
        # the hand model's own actuator order and names, unprefixed
        assert meta["hands"][side]["actuators"] == [n[3:] for n in names] == L["names"]
        np.testing.assert_allclose(z[f"{side}.finger_targets"], ctrl[:, sorted(h.finger_act)], atol=1e-9)
        with open(out / f"{side}.csv") as f:
            rows = list(csv.reader(f))
        assert rows[0][:8] == ["t", "wrist_x", "wrist_y", "wrist_z", "wrist_qw", "wrist_qx", "wrist_qy", "wrist_qz"]
        assert rows[0][8:] == L["names"] and len(rows) == STEPS + 2
        np.testing.assert_allclose(np.asarray(rows[1:], float)[:, 8:], z[f"{side}.finger_targets"], rtol=1e-7,
                                   atol=1e-8)
        # the wrist pose in the base frame, back in the world, is the root body at the wrist targets
        b = np.asarray(BASE[side], float)
        b[3:] /= np.linalg.norm(b[3:])
        d = mujoco.MjData(m)
        for k in (0, 7, STEPS):
            d.qpos[:] = sc.home_qpos
            d.qpos[h.wrist_qpos] = ctrl[k, h.wrist_act]
            mujoco.mj_kinematics(m, d)
            R = quat_to_mat(b[3:])
            np.testing.assert_allclose(R @ z[f"{side}.wrist_pos"][k] + b[:3], d.xpos[h.bodies[0]], atol=1e-9)
            qw = quat_mul(b[3:], z[f"{side}.wrist_quat"][k])
            assert abs(abs(np.dot(qw, d.xquat[h.bodies[0]])) - 1) < 1e-9
            if k:  # achieved: the recorded palm pose
                np.testing.assert_allclose(R @ z[f"{side}.wrist_pos_achieved"][k] + b[:3],
                                           rec["xpos"][0, k - 1, h.bodies[0]], atol=1e-9)
    rep = json.loads((out / "report.json").read_text())
    e = rep["hands"]["right"]["fingers"][0]
    x = z["right.finger_targets"][:, 0]
    lo, hi = e["range"]
    assert e["limit_margin"] == pytest.approx(np.minimum(x - lo, hi - x).min())
    assert e["max_vel_per_s"] == pytest.approx(np.abs(np.diff(x)).max() * 60.0)
    assert e["vel_margin"] == pytest.approx(6.0 - e["max_vel_per_s"])
    # user limits: a tiny velocity limit makes violations
    res2 = export_trajectory(run, tmp_path / "t2", limits="finger_vel=1e-9,wrist_lin_vel=1e-9")
    assert res2["hands"]["right"]["violations"]["finger_vel"] > 0
    assert res2["hands"]["left"]["violations"]["lin_vel"] > 0


def test_resampling_keeps_the_control_samples(run, tmp_path):
    from fold_warp.export.trajectory import export_trajectory

    export_trajectory(run, tmp_path / "a")
    r = export_trajectory(run, tmp_path / "b", rate_hz=120)
    za, zb = np.load(tmp_path / "a" / "trajectory.npz"), np.load(tmp_path / "b" / "trajectory.npz")
    assert r["frames"] == 2 * STEPS + 1
    for k in ("right.finger_targets", "left.wrist_pos", "left.wrist_quat"):
        np.testing.assert_allclose(zb[k][::2], za[k], atol=1e-9)
        # in between: within the neighbours' range (shape preserving, no overshoot) for the targets
    f = zb["right.finger_targets"]
    assert np.all(f[1::2] >= np.minimum(f[0:-1:2], f[2::2]) - 1e-12)
    assert np.all(f[1::2] <= np.maximum(f[0:-1:2], f[2::2]) + 1e-12)
    r25 = export_trajectory(run, tmp_path / "c", rate_hz=25)
    assert r25["frames"] == int(STEPS / 60 * 25) + 1
    q = np.load(tmp_path / "c" / "trajectory.npz")["right.wrist_quat"]
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)


def test_round_trip_replays_the_evaluation_rollout(run, tmp_path):
    """The exported files alone (wrist poses in a rotated base frame, targets in the hand's order),
    turned back into the simulation's controls, reproduce the evaluation rollout."""
    from fold_warp.export.trajectory import export_trajectory

    res = export_trajectory(run, tmp_path / "rt", base_frame=_base_args(), verify=True)
    rt = res["round_trip"]
    print("round trip:", json.dumps(rt))
    assert rt["ctrl_max_abs_err"] < 1e-9
    bs = rt["batchsim"]  # the evaluation's simulator, ctrl = the exported targets: the same rollout
    assert bs["ctrl_max_abs_err"] <= 1e-15  # one float64 rounding of the base-frame round trip (seen: 1.7e-18)
    assert bs["hand_body_pos_max_err_m"] < 1e-6 and bs["object_pos_max_err_m"] < 1e-6
    assert bs["object_rot_max_err_deg"] < 1e-3
    # through float32 actions: the interface inverts to one ulp of the targets (a wrong scale or offset
    # would be 1e-2 or more); contacts amplify that ulp, so the hands agree only to millimetres (seen:
    # 1.3 mm mean / 7 mm max on a rollout where the box then tipped the other way: 9 cm, 175 deg apart)
    fe = rt["foldenv_actions"]
    assert fe["ctrl_max_abs_err"] < 1e-6 and fe["hand_body_pos_mean_err_m"] < 5e-3
    cm = rt["c_mujoco"]  # another solver: the same motion, not the same contacts
    assert cm["hand_body_pos_mean_err_m"] < 0.01 and np.isfinite(cm["object_pos_max_err_m"])
    assert json.loads((tmp_path / "rt" / "report.json").read_text())["round_trip"] == rt


def _arm_bases(out_dir, back):
    z = np.load(out_dir / "trajectory.npz")
    bases = []
    for side in ("left", "right"):
        c = z[f"{side}.wrist_pos"].mean(0)  # world frame (no base given)
        bases.append(f"{side}=" + ",".join(f"{x:.9g}" for x in [c[0], c[1] - 0.3 - back, c[2] - 0.25, 1, 0, 0, 0]))
    return bases


def test_arm_reachability_placement_search_and_joint_trajectories(run, tmp_path):
    import mujoco

    from fold_warp.export.trajectory import export_trajectory
    from fold_warp.geometry import quat_to_mat

    arm = tmp_path / "arm.xml"
    arm.write_text(ARM_XML)
    export_trajectory(run, tmp_path / "w")
    ok = export_trajectory(run, tmp_path / "ok", base_frame=_arm_bases(tmp_path / "w", 0.0), arm_mjcf=str(arm))
    for side in ("left", "right"):
        assert ok["arm"][side]["reachable_fraction"] == 1.0
    assert ok["arm"]["object_offset_m"] == [0.0, 0.0, 0.0]
    z = np.load(tmp_path / "ok" / "trajectory.npz")
    m = mujoco.MjModel.from_xml_path(str(arm))
    d = mujoco.MjData(m)
    s = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "flange")
    for k in (0, STEPS // 2, STEPS):
        d.qpos[:] = z["right.arm_qpos"][k]
        mujoco.mj_kinematics(m, d)
        assert np.linalg.norm(d.site_xpos[s] - z["right.wrist_pos"][k]) < 0.005
        R = quat_to_mat(z["right.wrist_quat"][k])
        cosang = (np.trace(R @ d.site_xmat[s].reshape(3, 3).T) - 1) / 2
        assert np.degrees(np.arccos(np.clip(cosang, -1, 1))) < 2.0
    assert (tmp_path / "ok" / "right_arm.csv").is_file()
    # both bases 0.5 m further back: out of reach; the placement search brings the object towards them
    far = export_trajectory(run, tmp_path / "far", base_frame=_arm_bases(tmp_path / "w", 0.5), arm_mjcf=str(arm))
    rep = json.loads((tmp_path / "far" / "report.json").read_text())
    assert len(rep["arm"]["right"]["at_zero_offset"]["unreachable_frames"]) == STEPS + 1
    off = np.asarray(far["arm"]["object_offset_m"])
    print("placement offset:", off, far["arm"]["placement"])
    assert off[1] < -0.05
    for side in ("left", "right"):
        assert far["arm"][side]["reachable_fraction"] == 1.0, far["arm"]
    zf = np.load(tmp_path / "far" / "trajectory.npz")
    np.testing.assert_allclose(zf["right.wrist_pos"] - zf["right.wrist_pos_unshifted"],
                               np.broadcast_to(off, zf["right.wrist_pos"].shape), atol=1e-9)
    no = export_trajectory(run, tmp_path / "no", base_frame=_arm_bases(tmp_path / "w", 0.5), arm_mjcf=str(arm),
                           search_placement=False)
    assert no["arm"]["right"]["unreachable_frames"] == STEPS + 1


def test_cli_success_and_one_line_errors(run, tmp_path, capsys):
    from fold_warp.cli import main

    assert main(["export-trajectory", "--run-dir", str(run), "--out", str(tmp_path / "c"), "--rate-hz", "30",
                 "--base-frame", "0,0,0,1,0,0,0"]) == 0
    assert "wrote" in capsys.readouterr().out
    yml = tmp_path / "bases.yaml"
    yml.write_text("left: [0, 0, 0, 1, 0, 0, 0]\nright: {pos: [0.1, 0, 0], quat: [0, 0, 0, 1]}\n")
    assert main(["export-trajectory", "--run-dir", str(run), "--out", str(tmp_path / "y"), "--base-frame",
                 str(yml), "--json"]) == 0
    meta = json.loads((tmp_path / "y" / "metadata.json").read_text())
    assert meta["hands"]["right"]["base_frame"]["quat_wxyz"] == [0, 0, 0, 1]
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    empty = tmp_path / "empty_run"
    empty.mkdir()
    (empty / "config.yaml").write_text((run / "config.yaml").read_text())
    cases = [
        (["--base-frame", "1,2,3"], "7 finite numbers"),
        (["--base-frame", "middle=0,0,0,1,0,0,0"], "expected left, right or both"),
        (["--base-frame", "0,0,0,0,0,0,0"], "zero length"),
        (["--rate-hz", "0"], "--rate-hz"),
        (["--rate-hz", "fast"], "--rate-hz"),
        (["--out", str(blocker / "sub")], "not a folder"),
        (["--out", str(blocker)], "is a file"),
        (["--run-dir", str(empty)], "fold-warp evaluate"),
        (["--limits", "speed=3"], "unknown key"),
        (["--arm-mjcf", str(tmp_path / "nope.xml")], "no such file"),
    ]
    for extra, msg in cases:
        argv = ["export-trajectory", "--run-dir", str(run), "--out", str(tmp_path / "e")]
        for i in range(0, len(extra), 2):
            if extra[i] in argv:
                argv[argv.index(extra[i]) + 1] = extra[i + 1]
            else:
                argv += extra[i:i + 2]
        assert main(argv) == 2, extra
        err = capsys.readouterr().err.strip()
        assert err.startswith("error: ") and "\n" not in err and msg in err, (extra, err)
