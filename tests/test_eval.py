"""Evaluation metrics against hand-computed trajectories; USD export re-opened with pxr; the
evaluation of trained runs (replay row, hand tracking, the real first latent, one-line errors) and
the report."""

import json
import re

import numpy as np
import pytest

from fold_warp.eval.metrics import add_auc, aggregate, trajectory_metrics
from fold_warp.geometry import axis_angle_quat


def _traj(T=10):
    pos = np.zeros((T, 3))
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    arti = np.zeros(T)
    return pos, quat, arti


def test_no_failure_early_failure_and_threshold_edges():
    p, q, a = _traj()
    m = trajectory_metrics(p, q, a, p, q, a)
    assert m["sr"] == 1.0 and m["pos_cm"] == 0.0 and m["rot_deg"] == 0.0 and not m["diverged"]
    p2 = p.copy()
    p2[3:, 0] = 0.2  # 20 cm off from frame 3 on
    m = trajectory_metrics(p2, q, a, p, q, a)
    assert m["sr"] == pytest.approx(0.3) and m["length"] == 3
    assert m["pos_cm"] == pytest.approx(100 * 0.2 * 7 / 10)  # errors after the failure still count
    p3 = p.copy()
    p3[:, 0] = 0.15  # exactly at the threshold: not a failure (strictly greater fails)
    assert trajectory_metrics(p3, q, a, p, q, a)["sr"] == 1.0
    q40 = np.tile(axis_angle_quat([0, 0, 1], np.radians(39.9)), (10, 1))
    q41 = q40.copy()
    q41[5:] = axis_angle_quat([0, 0, 1], np.radians(40.5))
    assert trajectory_metrics(p, q40, a, p, q, a)["sr"] == 1.0
    m = trajectory_metrics(p, q41, a, p, q, a)
    assert m["sr"] == pytest.approx(0.5)
    assert m["rot_deg"] == pytest.approx((5 * 39.9 + 5 * 40.5) / 10, abs=1e-6)
    a2 = a + np.radians(10)
    assert trajectory_metrics(p, q, a2, p, q, a)["joint_deg"] == pytest.approx(10.0)
    bad = p.copy()
    bad[7] = np.nan
    m = trajectory_metrics(bad, q, a, p, q, a)
    assert m["diverged"] and m["sr"] == pytest.approx(0.7)
    with pytest.raises(Exception, match=r"\(T, 3\)"):
        trajectory_metrics(p[:, :2], q, a, p, q, a)


def test_macro_averages_exclude_diverged_cells_for_every_method():
    cells = [
        {"hand": "inspire", "task": "box", "method": "fold", "sr": 1.0, "pos_cm": 2.0, "rot_deg": 3.0, "joint_deg": 4.0},
        {"hand": "inspire", "task": "box", "method": "dexmachina", "sr": 0.5, "pos_cm": 4.0, "rot_deg": 5.0, "joint_deg": 6.0},
        {"hand": "inspire", "task": "mixer", "method": "fold", "sr": 0.8, "pos_cm": 1.0, "rot_deg": 1.0, "joint_deg": 1.0},
        {"hand": "inspire", "task": "mixer", "method": "dexmachina", "sr": 0.2, "pos_cm": 9.0, "rot_deg": 9.0,
         "joint_deg": 9.0, "diverged": True},
        {"hand": "allegro", "task": "box", "method": "fold", "sr": 0.6, "pos_cm": 3.0, "rot_deg": 2.0, "joint_deg": 2.0},
        {"hand": "allegro", "task": "box", "method": "dexmachina", "sr": 0.4, "pos_cm": 5.0, "rot_deg": 4.0, "joint_deg": 4.0},
    ]
    agg = aggregate(cells)
    assert agg["excluded_diverged"] == [["inspire", "mixer"]]
    assert agg["per_hand"]["fold"]["inspire"]["sr"] == pytest.approx(1.0)  # mixer excluded for fold too
    assert agg["overall"]["fold"]["sr"] == pytest.approx((1.0 + 0.6) / 2)
    assert agg["overall"]["dexmachina"]["pos_cm"] == pytest.approx((4.0 + 5.0) / 2)
    assert agg["n_cells"] == 4


def test_add_auc():
    pts = {"top": np.random.default_rng(0).normal(0, 0.05, (100, 3)), "bottom": np.zeros((1, 3))}
    p, q, a = _traj(20)
    assert add_auc(pts, p, q, a, p, q, a) == {"top": 1.0, "bottom": 1.0}
    off = add_auc(pts, p + [0.05, 0, 0], q, a, p, q, a)
    assert off["bottom"] == pytest.approx(4 / 9)  # below 0.06 .. 0.09 of the 9 thresholds 0.01 .. 0.09


def test_static_object_scores_an_object_that_never_moves():
    """The floor of every evaluation (eval.json's `static_object`, the learning check's row): the object
    held at frame 0 while the reference moves 1.1 cm a frame along x, turning 1 deg a frame, lid 0.5 deg."""
    from types import SimpleNamespace

    from fold_warp.eval.evaluate import static_object

    T, n = 61, 60
    t = np.arange(T)
    clip = SimpleNamespace(object_pos=np.stack([0.011 * t, 0 * t, 0 * t + 0.8], 1),
                           object_quat=np.stack([axis_angle_quat([0, 0, 1], np.radians(float(k))) for k in t]),
                           articulation=np.radians(0.5 * t))
    pts = {"bottom": np.zeros((1, 3))}  # a point at the origin: its ADD is the position offset alone
    m = static_object(clip, pts, n)
    assert m["length"] == 13 and m["sr"] == pytest.approx(13 / 60)  # frame 14 is 15.4 cm off
    assert m["pos_cm"] == pytest.approx(1.1 * np.mean(np.arange(1, 61)))
    assert m["rot_deg"] == pytest.approx(np.mean(np.arange(1, 61)), abs=1e-6)
    assert m["joint_deg"] == pytest.approx(0.5 * np.mean(np.arange(1, 61)))
    # ADD at frame k is 1.1 k cm: below the threshold of j cm in frames 1 .. j - 1
    assert m["add_auc"] == pytest.approx(np.mean([(j - 1) / 60 for j in range(1, 10)]))
    still = SimpleNamespace(object_pos=np.zeros((T, 3)), object_quat=np.tile([1.0, 0, 0, 0], (T, 1)),
                            articulation=np.zeros(T))
    assert static_object(still, pts, n)["sr"] == 1.0 and static_object(still, pts, n)["add_auc"] == 1.0


def test_usd_export_reopens_with_prims_time_range_and_transforms(allegro_box, tmp_path):
    pytest.importorskip("pxr")
    import mujoco
    from pxr import Usd, UsdGeom

    from fold_warp.export.usd import export_rollout

    scene = allegro_box
    m = scene.model
    d = mujoco.MjData(m)
    W, T = 2, 5
    xpos = np.zeros((W, T, m.nbody, 3))
    xquat = np.zeros((W, T, m.nbody, 4))
    for w in range(W):
        for t in range(T):
            d.qpos[:] = scene.home_qpos
            d.qpos[scene.obj_root_qpos + 2] += 0.01 * t + 0.1 * w
            mujoco.mj_kinematics(m, d)
            xpos[w, t], xquat[w, t] = d.xpos, d.xquat
    bodies = [scene.obj_bodies["bottom"], scene.obj_bodies["top"], int(scene.hands["right"].bodies[0])]
    N = 4
    anchors = np.random.default_rng(0).normal(size=(W, T, N, 3))
    forces = np.ones((W, T, N, 3))
    mask = np.ones((W, T, N), bool)
    out = export_rollout(m, bodies, xpos, xquat, tmp_path / "r.usda", 60.0, worlds=(0, 1), anchors=anchors,
                         forces=forces, mask=mask,
                         ghost=(bodies[:2], xpos[0, :, bodies[0]], xquat[0, :, bodies[0]], np.zeros(T)))
    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert stage.GetTimeCodesPerSecond() == 60.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, T - 1.0)
    prim = stage.GetPrimAtPath("/World/world_1/obj_bottom")
    assert prim.IsValid() and any(c.GetTypeName() == "Cube" for c in prim.GetChildren())
    xf = UsdGeom.Xformable(prim)
    for t in range(T):
        mat = xf.GetLocalTransformation(Usd.TimeCode(t))
        np.testing.assert_allclose(np.array(mat.ExtractTranslation()), xpos[1, t, bodies[0]], atol=1e-6)
    assert stage.GetPrimAtPath("/World/world_0/ghost_obj_top").IsValid()
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/World/world_0/force_field"))
    pts = np.array(curves.GetPointsAttr().Get(Usd.TimeCode(2)))
    np.testing.assert_allclose(pts[0], anchors[0, 2, 0], atol=1e-5)
    np.testing.assert_allclose(pts[1], anchors[0, 2, 0] + 0.01, atol=1e-5)
    with pytest.raises(Exception, match="not recorded"):
        export_rollout(m, bodies, xpos, xquat, tmp_path / "x.usda", 60.0, worlds=(5,))


# ---------------------------------------------------------------- evaluation of trained runs
# One tiny family of runs beside each other (imitator, encoder, residual, baseline), the evaluation
# shortened to STEPS control steps of the clip (the protocol itself is unchanged).

STEPS = 24
EPISODES = 2


@pytest.fixture(scope="module")
def runs(synth_root, tmp_path_factory):
    import torch

    from fold_warp.field.encoder import FieldEncoder
    from fold_warp.train import TrainConfig, train

    base = tmp_path_factory.mktemp("evalruns")
    kw = dict(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.horizon": 4, "ppo.minibatch": 16, "ppo.mini_epochs": 1,
                         "ppo.hidden": [32, 32], "checkpoint_every": 1, "bc_warmstart_steps": 50})
    train("imitator", TrainConfig(run_dir=str(base / "imitator"), epochs=1, **kw), progress=False)
    torch.manual_seed(0)  # an untrained encoder: any fixed weights show whether the latent is the real one
    (base / "encoder").mkdir()
    enc = FieldEncoder(128, force_scale=10.0)
    torch.save({"model": enc.state_dict(), "latent_dim": 128, "force_scale": 10.0}, base / "encoder" / "encoder.pt")
    # 0 epochs: the residual policy as created, its output layer zero-initialised
    train("residual", TrainConfig(run_dir=str(base / "residual"), epochs=0, **kw), progress=False)
    train("baseline", TrainConfig(run_dir=str(base / "baseline"), epochs=0, **kw), progress=False)
    return base, kw


@pytest.fixture(scope="module")
def evaluated(runs):
    from fold_warp.eval.evaluate import evaluate

    base, _ = runs
    return {st: evaluate(base / st, episodes=EPISODES, device="cpu", steps=STEPS)
            for st in ("imitator", "residual", "baseline")}


def _residual_env(base, kw, n=EPISODES):
    import yaml

    from fold_warp.rl import TrainConfig
    from fold_warp.rl.setup import setup_run
    from fold_warp.env import EnvConfig, FoldEnv
    from fold_warp.sim.voc import VOCCurriculum

    preset = yaml.safe_load((base / "residual" / "config.yaml").read_text())["preset"]
    scene, clip, ref = setup_run(TrainConfig(run_dir=str(base / "residual"), **kw), "residual")
    env = FoldEnv(scene, clip, ref, n, "cpu",
                  EnvConfig(mode="residual", random_start=False, early_termination=False, field=True,
                            terminate_on_overflow=False, auto_reset=False, field_config=dict(preset.get("field") or {}),
                            imitator_view=True, **(preset.get("env") or {})),
                  VOCCurriculum(clip.demo.T, enabled=False))
    return env, clip


def test_replay_row_is_the_imitators_mean_on_the_dynamic_object_at_zero_assistance(runs, evaluated):
    import torch

    from fold_warp.eval.metrics import HAND_KEYS, KEYS
    from fold_warp.rl.checkpoint import load_policy

    base, kw = runs
    res = evaluated["residual"]
    rep = res["replay"]
    assert rep["available"] and rep["method"] == "replay" and "inside the residual policy" in rep["source"]
    # a direct rollout: the stage-1 imitator's deterministic mean on its stage-1 view of the native
    # observation (the last columns: the object at its reference state), residual mode (dynamic
    # object, field on), VOC exactly zero, the start state's field computed first
    imitator = load_policy(base / "imitator" / "checkpoints" / "policy.pt")
    env, clip = _residual_env(base, kw)
    assert float(env.kp_gain.abs().max()) == 0.0 and float(env.force_range.abs().max()) == 0.0
    env.field.compute()
    obs = env.observations()
    native = (obs.shape[1] - 128) // 2
    assert native == imitator.norm.mean.shape[0]
    pos, quat, alpha = [], [], []
    for _ in range(STEPS):
        with torch.no_grad():
            obs, _, _, _ = env.step(imitator.mean_action(obs[:, -native:]))
        p, q, _, _, al, _ = env.object_state()
        pos.append(p.numpy().copy())
        quat.append(q.numpy().copy())
        alpha.append(al.numpy().copy())
    pos, quat, alpha = np.stack(pos, 1), np.stack(quat, 1), np.stack(alpha, 1)
    sl = slice(1, STEPS + 1)
    direct = [trajectory_metrics(pos[w], quat[w], alpha[w], clip.object_pos[sl], clip.object_quat[sl],
                                 clip.articulation[sl]) for w in range(EPISODES)]
    for k in ("sr", "pos_cm", "rot_deg", "joint_deg"):
        assert rep["aggregate"][k] == pytest.approx(np.mean([d[k] for d in direct]), abs=1e-6), k
    assert rep["aggregate"]["pos_cm"] > 0.01  # the object is dynamic: not the prescribed reference
    # a residual policy whose output layer is still zero is exactly the replay
    for k in KEYS + HAND_KEYS:
        assert res["aggregate"][k] == rep["aggregate"][k], k
    z = np.load(base / "residual" / "eval_frames.npz")
    np.testing.assert_allclose(z["replay_pos_err_m"], z["pos_err_m"], atol=0)


def test_every_evaluation_carries_the_static_object_floor(runs, evaluated):
    """eval.json's `static_object`: the clip's object held at frame 0 over the evaluated frames, scored by
    the same metrics as the rows (the same for every stage of one clip)."""
    from fold_warp.eval.evaluate import static_object
    from fold_warp.eval.metrics import sample_part_points
    from fold_warp.rl import TrainConfig
    from fold_warp.rl.setup import setup_run

    base, kw = runs
    scene, clip, _ = setup_run(TrainConfig(run_dir=str(base / "residual"), **kw), "residual")
    want = static_object(clip, sample_part_points(scene.obj, 300, 0), STEPS)
    for st, ev in evaluated.items():
        got = ev["static_object"]
        assert got["frames"] == ev["frames"] == STEPS and got["what"].startswith("the object held"), st
        assert {k: got[k] for k in want} == want, st
    assert want["sr"] == 1.0  # in its first STEPS frames the synthetic ketchup has not left the SR thresholds


def test_baseline_replay_comes_from_the_sibling_imitator_or_says_there_is_none(runs, evaluated, tmp_path):
    import shutil

    from fold_warp.eval.evaluate import evaluate

    base, _ = runs
    rep = evaluated["baseline"]["replay"]
    assert rep["available"] and rep["imitator"] == str(base / "imitator" / "checkpoints" / "policy.pt")
    # the same imitator in the same environment: the residual run's replay, number for number
    assert rep["aggregate"] == evaluated["residual"]["replay"]["aggregate"]
    lone = tmp_path / "lone" / "baseline"
    shutil.copytree(base / "baseline", lone)
    res = evaluate(lone, episodes=1, device="cpu", steps=2)
    assert res["replay"]["available"] is False and "imitator" in res["replay"]["reason"]
    assert json.loads((lone / "eval.json").read_text())["replay"]["available"] is False


def test_imitator_row_reports_hand_tracking(runs, evaluated):
    import torch

    from fold_warp.eval.evaluate import eval_env, rollout
    from fold_warp.eval.metrics import HAND_KEYS
    from fold_warp.rl import TrainConfig
    from fold_warp.rl.setup import setup_run

    base, kw = runs
    res = evaluated["imitator"]
    assert "prescribed" in res["object"]
    assert all(np.isfinite(res["aggregate"][k]) for k in HAND_KEYS)
    assert res["replay"]["available"] and res["replay"]["source"] == "this run's policy"
    assert res["replay"]["aggregate"] == evaluated["residual"]["replay"]["aggregate"]
    # the reference actions replayed: zero commanded-target error, sub-centimetre tracking
    scene, clip, ref = setup_run(TrainConfig(run_dir=str(base / "imitator"), **kw), "imitator")
    env = eval_env(scene, clip, ref, 1, "cpu", "imitator", {})
    h = {k[5:]: v[0].mean() for k, v in rollout(env, lambda o: env.reference_action(), 20).items()
         if k.startswith("hand_")}
    assert h["joint_target_deg"] < 1e-3
    assert h["joint_pos_deg"] < 2.0 and h["keypoint_cm"] < 1.0 and h["fingertip_cm"] < 1.0
    assert h["wrist_pos_cm"] < 1.0 and h["wrist_rot_deg"] < 2.0
    # the right wrist commanded 5 cm up (0.5 x 0.1 m per unit action; up, where nothing is in its way:
    # sideways the xhand's fingers meet the bottle): 2.5 cm mean over both hands
    env = eval_env(scene, clip, ref, 1, "cpu", "imitator", {})
    o = env.n_act[0]

    def shifted(_):
        a = env.reference_action()
        a[:, o + 2] = 0.5
        return a

    arr = rollout(env, shifted, 20)
    assert arr["hand_wrist_pos_cm"][0, 10:].mean() == pytest.approx(2.5, abs=0.4)
    assert arr["hand_joint_target_deg"][0].max() < 1e-3


def test_first_observation_carries_the_real_latent(runs, monkeypatch, tmp_path):
    import shutil

    import torch
    import warp as wp

    import fold_warp.rl.checkpoint as checkpoint
    from fold_warp.eval.evaluate import evaluate
    from fold_warp.rl.checkpoint import load_encoder

    base, kw = runs
    seen = []
    load = checkpoint.load_run_policy

    def recording(run, device="cpu"):
        p, path = load(run, device)
        act = p.act

        def rec(obs, deterministic=False):
            seen.append(obs.clone())
            return act(obs, deterministic)

        p.act = rec
        return p, path

    monkeypatch.setattr(checkpoint, "load_run_policy", recording)
    for st in ("residual", "encoder"):  # a copy: the shared runs keep their full evaluation
        shutil.copytree(base / st, tmp_path / st)
    evaluate(tmp_path / "residual", episodes=EPISODES, device="cpu", steps=1, replay=False)
    native = (seen[0].shape[1] - 128) // 2  # [native, latent, the imitator's view]
    first = seen[0][:, native:native + 128]
    # the encoder applied to the field of the initial state
    env, _ = _residual_env(base, kw)
    enc = load_encoder(base / "encoder" / "encoder.pt")
    ws, ff = env.field.warp_solver, env.field

    def encode():
        with torch.no_grad():
            return enc(wp.to_torch(ws.pos).float(), wp.to_torch(ws.nrm).float(), wp.to_torch(ff.forces),
                       wp.to_torch(ff.mask).bool(), env.anchor_part)

    stale = encode()  # the field as a reset leaves it (never computed for this state)
    env.field.compute()
    want = encode()
    assert float(first.abs().max()) > 1e-3 and float((want - stale).abs().max()) > 1e-3
    torch.testing.assert_close(first, want, atol=1e-5, rtol=1e-5)


def test_missing_encoder_is_a_one_line_error(runs, tmp_path, capsys):
    import shutil

    from fold_warp.cli import main
    from fold_warp.errors import FoldError
    from fold_warp.eval.evaluate import evaluate

    base, _ = runs
    run = tmp_path / "noenc" / "residual"
    shutil.copytree(base / "residual", run)
    with pytest.raises(FoldError, match=r"encoder\.pt.*fold-warp train encoder"):
        evaluate(run, device="cpu", steps=1)
    assert main(["evaluate", "--run-dir", str(run), "--device", "cpu"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and str(tmp_path / "noenc" / "encoder" / "encoder.pt") in err


def test_observation_size_mismatch_is_a_one_line_error(runs, tmp_path, capsys):
    import shutil

    import yaml

    from fold_warp.cli import main

    base, _ = runs
    run = tmp_path / "other" / "baseline"
    shutil.copytree(base / "baseline", run)
    shutil.copytree(base / "encoder", run.parent / "encoder")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg["preset"]["append_field_latent"] = True  # the environment now appends the 128-d latent
    (run / "config.yaml").write_text(yaml.safe_dump(cfg))
    assert main(["evaluate", "--run-dir", str(run), "--device", "cpu"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err
    a, b = map(int, re.search(r"takes (\d+) observations.* gives (\d+)", err).groups())
    assert b == a + 128 and "hand" in err and "preset" in err


def test_report_has_one_replay_row_per_cell_and_hand_tracking_for_the_imitator(runs, evaluated, tmp_path, capsys):
    import csv

    from fold_warp.cli import main
    from fold_warp.errors import FoldError
    from fold_warp.eval.report import report

    base, _ = runs
    res = report([base / "imitator", base / "residual", base / "baseline"], tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert res["notes"] == []  # every run has its replay, and they agree
    obj = md.split("## Object tracking per hand and task")[1].split("## Macro")[0]
    rows = [ln for ln in obj.splitlines() if ln.startswith("| ") and "method" not in ln]
    assert [r.split(" | ")[0] for r in rows] == ["| replay", "| baseline", "| residual"]  # no imitator row here
    rep = evaluated["residual"]["replay"]["aggregate"]
    assert f"{rep['sr']:.3f} | {rep['add_auc']:.3f} | {rep['pos_cm']:.3f}" in rows[0]
    for row, st in ((rows[1], "baseline"), (rows[2], "residual")):
        a = evaluated[st]["aggregate"]
        assert f"| {a['sr']:.3f} | {a['add_auc']:.3f} | {a['pos_cm']:.3f} | {a['rot_deg']:.3f} |" in row
    hand = md.split("## Hand tracking")[1]
    imi = [ln for ln in hand.splitlines() if ln.startswith("| imitator")]
    assert len(imi) == 1 and f"{evaluated['imitator']['aggregate']['keypoint_cm']:.3f}" in imi[0]
    with open(tmp_path / "rep" / "metrics.csv") as f:
        table = list(csv.DictReader(f))
    cell = [r for r in table if r["task"] != "all"]
    assert sorted(r["method"] for r in cell) == ["baseline", "imitator", "replay", "residual"]
    r = next(r for r in cell if r["method"] == "replay")
    assert float(r["sr"]) == pytest.approx(rep["sr"]) and float(r["wrist_pos_cm"]) == pytest.approx(rep["wrist_pos_cm"])
    r = next(r for r in cell if r["method"] == "imitator")
    assert r["sr"] == "" and float(r["keypoint_cm"]) == pytest.approx(evaluated["imitator"]["aggregate"]["keypoint_cm"])
    assert res["aggregate"]["overall"]["replay"]["sr"] == pytest.approx(rep["sr"])
    # an unwritable --out: one line
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(FoldError, match="cannot write"):
        report([base / "residual"], blocker / "rep")
    assert main(["report", "--runs", str(base / "residual"), "--out", str(blocker)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: report --out") and "\n" not in err


def test_replays_of_one_imitator_differing_in_the_last_digits_agree():
    """On a GPU two rollouts of one imitator differ in the last digits (the contact sums' order): the
    report's note that two runs' replays differ fired on the first H200 sweep for 1e-7. It now
    fires beyond REPLAY_RTOL, names the metric and the size, and labels the residual's imitator as
    the one inside its policy file."""
    from fold_warp.eval.evaluate import FROZEN_IMITATOR
    from fold_warp.eval.report import REPLAY_RTOL, _imitator, collect_cells

    agg = {"sr": 0.55, "pos_cm": 12.7347, "rot_deg": 12.2788, "joint_deg": 34.78, "contact_mean": 0.81}

    def ev(method, a, source):
        return {"method": method, "hand": "allegro", "task": "box", "aggregate": {**agg, "sr": 0.5},
                "replay": {"method": "replay", "available": True, "imitator": f"/r/{method}/x.pt", "source": source,
                           "aggregate": a}}

    res = ev("residual", agg, FROZEN_IMITATOR)
    close = {**agg, "pos_cm": agg["pos_cm"] * (1 + 0.5 * REPLAY_RTOL)}
    *_, notes, _ = collect_cells([("R", res), ("B", ev("baseline", close, "the sibling imitator run"))])
    assert notes == []
    far = {**agg, "rot_deg": agg["rot_deg"] + 0.5}
    *_, notes, _ = collect_cells([("R", res), ("B", ev("baseline", far, "the sibling imitator run"))])
    assert len(notes) == 1 and "rot_deg, by 0.5" in notes[0] and "(imitator /r/baseline/x.pt)" in notes[0]
    assert "(the imitator inside /r/residual/x.pt)" in notes[0]
    assert _imitator({"imitator": None}) == ""


# ---------------------------------------------------------------- the CHORD rows
@pytest.fixture(scope="module")
def chord_evaluated(runs):
    """`chord` and `chord-fold` runs beside the others (1 epoch; chord-fold reads the same encoder),
    evaluated like them."""
    from fold_warp.eval.evaluate import evaluate
    from fold_warp.train import TrainConfig, train

    base, kw = runs
    for st in ("chord", "chord-fold"):
        train(st, TrainConfig(run_dir=str(base / st), epochs=1, **kw), progress=False)
    return {st: evaluate(base / st, episodes=EPISODES, device="cpu", steps=STEPS) for st in ("chord", "chord-fold")}


def test_chord_rows_report_cws_mean_of_the_recorded_rewards(runs, chord_evaluated):
    from fold_warp.eval.metrics import CHORD_KEYS, HAND_KEYS, cws_mean

    base, _ = runs
    for st, res in chord_evaluated.items():
        saved = json.loads((base / st / "eval.json").read_text())
        assert saved["method"] == st and tuple(saved["metrics"]) == CHORD_KEYS
        z = np.load(base / st / "eval_frames.npz")
        assert z["cws"].shape == (EPISODES, STEPS) and np.isfinite(z["cws"]).all()
        for w, r in enumerate(saved["rollouts"]):
            assert r["cws_mean"] == cws_mean(z["cws"][w]) and "contact_mean" not in r
        want = np.mean([cws_mean(z["cws"][w]) for w in range(EPISODES)])
        assert saved["aggregate"]["cws_mean"] == pytest.approx(want)
        assert "contact_mean" not in saved["aggregate"] and all(k in saved["aggregate"] for k in HAND_KEYS)
    assert float(np.load(base / "chord" / "eval_frames.npz")["cws"].max()) > 0.0  # the demo's contacts supported


def test_chord_replay_is_the_zero_action_in_the_runs_environment(runs, chord_evaluated):
    """The CHORD rows have no imitator: their replay commands the reference exactly, which for CHORD's
    residual control is the zero action, in the run's own environment at zero assistance."""
    import torch

    from fold_warp.eval.evaluate import eval_env, rollout, score
    from fold_warp.eval.metrics import CHORD_KEYS, sample_part_points
    from fold_warp.rl import TrainConfig
    from fold_warp.rl.setup import setup_run
    from fold_warp.rl.stages import STAGES

    base, kw = runs
    rep = chord_evaluated["chord"]["replay"]
    assert rep["available"] and rep["method"] == "replay (zero action)" and "imitator" not in rep
    assert rep["aggregate"] == chord_evaluated["chord-fold"]["replay"]["aggregate"]  # the same control, no field
    scene, clip, ref = setup_run(TrainConfig(run_dir=str(base / "chord"), **kw), "chord")
    st = STAGES["chord"]
    env = eval_env(scene, clip, ref, EPISODES, "cpu", st.mode, {}, rewards=st.rewards, env=st.env, field=False)
    assert float(env.reference_action().abs().max()) == 0.0
    arr = rollout(env, lambda o: torch.zeros(EPISODES, env.action_dim), STEPS, record_field=False,
                  record_bodies=False)
    _, agg, _ = score(arr, clip, sample_part_points(scene.obj, 300, 0), CHORD_KEYS)
    for k in CHORD_KEYS:
        assert rep["aggregate"][k] == pytest.approx(agg[k], abs=1e-9), k
    assert rep["aggregate"]["wrist_pos_cm"] < 1.0  # the reference wrists commanded: tracked within a centimetre


def test_report_shows_cws_mean_for_chord_rows_and_contact_mean_for_the_others(runs, evaluated, chord_evaluated,
                                                                               tmp_path):
    import csv

    from fold_warp.eval.report import report

    base, _ = runs
    res = report([base / "residual", base / "baseline", base / "chord", base / "chord-fold"], tmp_path / "rep")
    md = (tmp_path / "rep" / "report.md").read_text()
    assert res["notes"] == []
    main = md.split("## Object tracking per hand and task")[1].split("## CHORD comparison")[0]
    chord = md.split("## CHORD comparison: object tracking per hand and task")[1].split("## Hand tracking")[0]
    for text, has, lacks in ((main, "Contact Mean", "CWS Mean"), (chord, "CWS Mean", "Contact Mean")):
        heads = [ln for ln in text.splitlines() if ln.startswith("| method")]
        assert len(heads) == 2 and all(h.rstrip().endswith(f"| {has} |") and lacks not in h for h in heads)

    def rows(text):
        return [ln for ln in text.split("## ")[0].splitlines() if ln.startswith("| ") and "method" not in ln]

    assert [r.split(" | ")[0] for r in rows(main)] == ["| replay", "| baseline", "| residual"]
    assert [r.split(" | ")[0] for r in rows(chord)] == ["| replay (zero action)", "| chord", "| chord-fold"]
    for row, e in zip(rows(chord), [chord_evaluated["chord"]["replay"], *chord_evaluated.values()]):
        a = e["aggregate"]
        assert row.endswith(f"| {a['sr']:.3f} | {a['add_auc']:.3f} | {a['pos_cm']:.3f} | {a['rot_deg']:.3f} | "
                            f"{a['joint_deg']:.3f} | {a['cws_mean']:.3f} |")
    a = evaluated["residual"]["aggregate"]
    assert rows(main)[2].endswith(f"| {a['joint_deg']:.3f} | {a['contact_mean']:.3f} |")
    # each comparison its own macro-averages; metrics.csv has both contact columns, each row one of them
    cws = chord_evaluated["chord"]["aggregate"]["cws_mean"]
    assert res["chord"]["overall"]["chord"]["cws_mean"] == pytest.approx(cws)
    assert set(res["aggregate"]["overall"]) == {"replay", "baseline", "residual"}
    with open(tmp_path / "rep" / "metrics.csv") as f:
        table = {(r["method"], r["task"]): r for r in csv.DictReader(f)}
    r = table[("chord", "ketchup-30-130-s01-use_01")]
    assert r["contact_mean"] == "" and float(r["cws_mean"]) == pytest.approx(cws)
    r = table[("residual", "ketchup-30-130-s01-use_01")]
    assert r["cws_mean"] == "" and float(r["contact_mean"]) == pytest.approx(a["contact_mean"])
    hand = md.split("## Hand tracking")[1]
    assert any(ln.startswith("| replay (zero action) |") for ln in hand.splitlines())


def test_chord_round_trip_inverts_residual_finger_actions(runs, chord_evaluated, tmp_path):
    """export-trajectory --verify on a chord run: its fingers are residual on the reference, so the
    exported targets turn back into actions through that mapping (the absolute mapping gave targets
    off by the reference's finger positions)."""
    from fold_warp.export.trajectory import export_trajectory

    base, _ = runs
    rt = export_trajectory(base / "chord", tmp_path / "rt", verify=True)["round_trip"]
    assert rt["foldenv_actions"]["ctrl_max_abs_err"] < 1e-5, rt["foldenv_actions"]
    assert rt["batchsim"]["ctrl_max_abs_err"] == 0.0
