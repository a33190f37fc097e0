"""The CHORD methods (`chord`, `chord-fold`): their stage rows and sweep grids, the `chord` preset
(20 Hz control, motion_speed 0.5, 12,000 epochs) and the clip timing it sets, against analytic
cases; the trained and evaluated rows are in tests/test_eval.py."""

import numpy as np
import pytest

from fold_warp.rl.preset import Preset
from fold_warp.rl.stages import CHORD_ENV, METHODS, STAGES

# FoLD.tex, Table "Complete sequences used in the CHORD comparison": source frames -> evaluation states
CHORD_TABLE = {"s01_box_use_01": (889, 1184), "s07_box_grab_01": (725, 965), "s01_notebook_use_01": (669, 890),
               "s01_laptop_use_01": (653, 869), "s01_waffleiron_use_01": (605, 805)}


def _linear_demo(T, v, w_rate, a_rate, fps=30.0):
    """A demo moving at constant velocity `v`, angular rate `w_rate` about a fixed axis and
    articulation rate `a_rate` (source frames at `fps`)."""
    from scipy.spatial.transform import Rotation

    from fold_warp.data.demo import Demo, HandTrack

    t = np.arange(T) / fps
    axis = np.array([0.0, 0.6, 0.8])
    R = Rotation.from_rotvec(np.outer(w_rate * t, axis)).as_matrix()
    q = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
    hands = {s: HandTrack(np.outer(t, v), R.copy()) for s in ("left", "right")}
    part = (np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0.0]]), np.array([[0, 1, 2]]))
    return Demo("s01/x_use_01", "x", np.outer(t, v), q, a_rate * t, fps, hands, {"top": part, "bottom": part}), axis


def test_chord_rows_are_chords_control_without_an_imitator():
    from fold_warp.env import EnvConfig

    p = Preset()
    for name, latent in (("chord", "none"), ("chord-fold", "encoder")):
        s = STAGES[name]
        assert METHODS[name] is s and s.budget_key == name and s.replay == "reference"
        assert (s.mode, s.rewards, s.voc, s.policy, s.latent_source(p)) == ("baseline", "chord", True, "actor_critic",
                                                                             latent)
        assert s.env == CHORD_ENV and "imitator" not in s.chain(p)
    assert STAGES["chord"].inputs(p) == () and STAGES["chord-fold"].inputs(p) == ("encoder",)
    assert CHORD_ENV == {"finger_action": "residual", "wrist_scale": (0.05, 0.15), "finger_scale": 0.15}
    assert EnvConfig().finger_scale == CHORD_ENV["finger_scale"]  # the env's default is CHORD's too


def test_control_substeps_and_the_preset_timing_checks():
    from fold_warp.errors import SimulationError
    from fold_warp.errors import TrainError
    from fold_warp.sim.scene import TIMESTEP, control_substeps

    assert [control_substeps(hz) for hz in (60, 40, 30, 20, 120)] == [2, 3, 4, 6, 1]
    assert control_substeps(20.0) * TIMESTEP == pytest.approx(1 / 20)
    for bad in (25, 0, 240):
        with pytest.raises(SimulationError, match="whole number"):
            control_substeps(bad)
    with pytest.raises(TrainError, match="control_hz: control rate 25 Hz"):
        Preset.load("quickstart", {"control_hz": 25})
    with pytest.raises(TrainError, match="motion_speed: expected a positive speed"):
        Preset.load("quickstart", {"motion_speed": 0})
    q = Preset.load("quickstart")
    assert (q.control_hz, q.motion_speed) == (60.0, None)  # the other presets keep 60 Hz and the task's speed


def test_the_chord_preset_is_the_papers_chord_setup():
    c, p = Preset.load("chord"), Preset.load("paper")
    assert (c.control_hz, c.motion_speed) == (20.0, 0.5)
    assert c.epochs_for(STAGES["chord"]) == c.epochs_for(STAGES["chord-fold"]) == 12000
    assert c.after_zero_epochs >= 12000  # the whole budget: no stop after the VOC reached zero
    assert c.epochs_for(STAGES["encoder"]) == 300 and "chord" not in c.bc_warmstart_stages
    # everything else is the paper preset's: PPO, the VOC schedule, the field, the encoder, the latent
    assert (c.ppo, c.voc, c.field, c.encoder, c.latent_dim) == (p.ppo, p.voc, p.field, p.encoder, 128)
    from fold_warp.data.tasks import load_task

    for name in CHORD_TABLE:  # the five sequences are at half speed on their own too
        assert load_task(name).motion_speed == 0.5 and c.timed_task(load_task(name)).motion_speed == 0.5
    assert c.timed_task(load_task("box-30-230-s01-use_01")).motion_speed == 0.5  # the preset's speed wins
    assert Preset().timed_task(load_task("box-30-230-s01-use_01")).motion_speed == 1.0


def test_half_speed_at_20_hz_resamples_the_clip_with_halved_velocities():
    """motion_speed 0.5 at 20 Hz: a 1 s demo (31 frames at 30 Hz) lasts 2 s, 41 control steps 0.05 s
    apart, each 0.025 s of the demonstration; constant source velocities v, w, a give exactly v/2,
    w/2, a/2."""
    from fold_warp.data.clips import resample
    from fold_warp.data.tasks import Task
    from fold_warp.geometry import quat_to_mat
    from scipy.spatial.transform import Rotation

    v, w_rate, a_rate = np.array([0.1, -0.2, 0.05]), 0.7, 0.3
    demo, axis = _linear_demo(31, v, w_rate, a_rate)
    c = Preset.load("chord")
    clip = resample(demo, c.timed_task(Task("x", "x", "s01/x_use_01")), c.control_hz)
    k = np.arange(41)
    src = 0.025 * k  # demonstration time of control step k
    assert clip.n_steps == 41 and clip.rate_hz == 20.0
    np.testing.assert_allclose(clip.time, 0.05 * k, atol=1e-12)
    np.testing.assert_allclose(clip.object_pos, np.outer(src, v), atol=1e-12)
    np.testing.assert_allclose(clip.articulation, a_rate * src, atol=1e-12)
    np.testing.assert_allclose(quat_to_mat(clip.object_quat), Rotation.from_rotvec(np.outer(w_rate * src, axis))
                               .as_matrix(), atol=1e-12)
    np.testing.assert_allclose(clip.object_lin_vel, np.tile(0.5 * v, (41, 1)), atol=1e-9)
    np.testing.assert_allclose(clip.object_ang_vel, np.tile(0.5 * w_rate * axis, (41, 1)), atol=1e-9)
    np.testing.assert_allclose(clip.articulation_vel, 0.5 * a_rate, atol=1e-9)
    np.testing.assert_allclose(clip.wrist_pos["right"], np.outer(src, v), atol=1e-12)


def test_step_counts_against_the_papers_chord_table():
    """CHORD's table: floor(D) evaluation states, D = (T - 1) (20 / 30) / 0.5 control steps; fold_warp
    keeps every control instant within the demonstration, floor(D) + 1 states, so its post-action
    frames (the metric samples) are CHORD's state count."""
    from fold_warp.data.clips import resample
    from fold_warp.data.tasks import Task

    c = Preset.load("chord")
    for name, (T, states) in CHORD_TABLE.items():
        demo, _ = _linear_demo(T, np.array([0.01, 0, 0]), 0.1, 0.1)
        clip = resample(demo, c.timed_task(Task(name, "x", "s01/x_use_01")), c.control_hz)
        assert int(np.floor((T - 1) * 20 / 30 / 0.5 + 1e-9)) == states, name
        assert clip.n_steps == states + 1, name


def test_the_chord_preset_reaches_the_environment(synth_root, tmp_path):
    """The run's clip, environment and physics at the preset's timing: 20 Hz (6 physics steps of
    1/120 s per control step, the VOC's wrench held 0.05 s) with the demonstration at half speed,
    CHORD's control and rewards; the zero action commands the reference exactly."""
    import torch

    from fold_warp.rl import TrainConfig
    from fold_warp.rl.setup import setup_run
    from fold_warp.train.runner import _make_env

    preset = Preset.load("chord", {"ppo.num_envs": 2})
    cfg = TrainConfig(hand="xhand", task="ketchup-30-70-s01-use_01", root=str(synth_root), preset="chord",
                      run_dir=str(tmp_path / "chord"), device="cpu")
    scene, clip, ref = setup_run(cfg, "chord", preset)
    n = int(np.floor(39 / 30 / 0.5 * 20 + 1e-9)) + 1  # 40 source frames at 30 Hz, half speed, 20 Hz
    assert (clip.rate_hz, clip.task.motion_speed, clip.n_steps, ref.qpos.shape[0]) == (20.0, 0.5, n, n)
    assert ref.rate_hz == 20.0
    env = _make_env(STAGES["chord"], scene, clip, ref, preset, cfg)
    c = env.config
    assert (c.mode, c.rewards, c.finger_action, tuple(c.wrist_scale), c.finger_scale, c.field) == \
        ("baseline", "chord", "residual", (0.05, 0.15), 0.15, False)
    assert env.substeps == 6 and env.sim.substeps == 6 and env.voc_dt == pytest.approx(0.05) and env.T == n
    assert env.voc.enabled_at_start and env.wrench_support is not None
    t0, tn = float(env.sim.torch_view("time")[0]), env.t.long() + 1  # (random start frames)
    a = env.reference_action()
    assert float(a.abs().max()) == 0.0  # residual control: the reference is the zero action
    _, _, _, info = env.step(a)
    assert float(env.sim.torch_view("time")[0]) - t0 == pytest.approx(6 / 120, abs=1e-6)
    assert info["cws_reward"].shape == (2,) and torch.isfinite(info["cws_reward"]).all()
    # the reference wrist targets of the next step commanded exactly
    torch.testing.assert_close(env.views["ctrl"][:, env.wrist_act[0]], env.r_wrist_q[tn, 0])


def test_the_chord_sweep_grids_load():
    from fold_warp.train.sweep import cell_stages, load_grid

    g = load_grid("configs/sweeps/chord.yaml")
    assert g["methods"] == ["chord", "chord-fold"] and g["preset"] == "chord"
    assert sorted(g["tasks"]) == sorted(CHORD_TABLE)
    assert cell_stages(g) == ["chord", "encoder", "chord-fold"]
    q = load_grid("configs/sweeps/chord_quickstart.yaml")
    p = Preset.load(q["preset"], q["overrides"])
    assert (p.control_hz, p.motion_speed) == (20.0, 0.5)


@pytest.mark.slow
def test_the_chord_quickstart_sweep_trains_evaluates_and_reports(synth_root, tmp_path):
    import yaml

    from fold_warp.train.sweep import sweep

    grid = yaml.safe_load(open("configs/sweeps/chord_quickstart.yaml"))
    grid["run_root"] = str(tmp_path / "sw")
    (tmp_path / "g.yaml").write_text(yaml.safe_dump(grid))
    res = sweep(tmp_path / "g.yaml", synth_root, "cpu")
    assert res["cells"] == {"xhand/ketchup-30-130-s01-use_01": {"chord": "trained", "encoder": "trained",
                                                                 "chord-fold": "trained"}}
    md = (tmp_path / "sw" / "report" / "report.md").read_text()
    assert "## CHORD comparison: object tracking" in md and "| CWS Mean |" in md and "Contact Mean |" not in md
    import json

    e = json.loads((tmp_path / "sw" / "xhand" / "ketchup-30-130-s01-use_01" / "chord" / "eval.json").read_text())
    assert e["rate_hz"] == 20.0 and e["motion_speed"] == 0.5 and e["frames"] == 132
