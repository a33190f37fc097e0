"""The typed training preset (rl/preset.py): types and overrides, one-line errors naming the key, the
run record (config.yaml) read back, runs started before the preset was typed, and one latent width
(`latent_dim`) that the encoder, the environment, the residual policy and the evaluation all follow."""

import numpy as np
import pytest
import torch
import yaml

from fold_warp.errors import TrainError
from fold_warp.rl.checkpoint import json_safe
from fold_warp.rl.preset import Preset, apply_overrides, load_preset

TASK = "ketchup-30-130-s01-use_01"


def test_overrides_are_typed():
    p = Preset.load("quickstart", {"ppo.lr": "1e-4", "ppo.hidden": "[32,32]", "env.nconmax": "64",
                                   "forced_zero_epoch": "null", "voc.kp": "40", "field.contact_threshold": 0.03})
    assert p.ppo.lr == 1e-4 and isinstance(p.ppo.lr, float)  # YAML 1.1 reads 1e-4 as a string
    assert p.ppo.hidden == (32, 32) and p.env == {"task_termination": 0.6, "nconmax": 64}  # the preset's + the override
    assert p.forced_zero_epoch is None and p.voc.kp == 40.0 and isinstance(p.voc.kp, float)
    assert p.field.contact_threshold == 0.03
    raw = load_preset("quickstart")
    assert p.ppo.num_envs == raw["ppo"]["num_envs"] == 16 and p.epochs == raw["epochs"]
    assert Preset.load("paper").ppo.num_envs == 4096 and Preset.load("paper").epochs["residual"] is None


@pytest.mark.parametrize("override, message", [
    ({"ppo.lrr": 1}, r"preset quickstart: unknown key ppo.lrr \(did you mean ppo.lr\?"),
    ({"ppo.lr": "fast"}, r"preset quickstart: ppo.lr: expected a number, got 'fast'"),
    ({"ppo.num_envs": 4.5}, r"ppo.num_envs: expected an integer, got 4.5"),
    ({"ppo.value_norm": "yes please"}, r"ppo.value_norm: expected true/false"),
    ({"epochs.nosuch": 3}, r"unknown key epochs.nosuch \(known: imitator, encoder, residual, baseline, chord, "
                            r"chord-fold\)"),
    ({"env.early_termination": False}, r"env.early_termination is not a preset setting"),
    ({"env.nosuch": 1}, r"unknown key env.nosuch"),
    ({"encoder.latent_dim": 32}, r"unknown key encoder.latent_dim \(it is latent_dim now\)"),
    ({"bc_warmstart_stages": ["imitator", "nosuch"]}, r"bc_warmstart_stages: unknown stage 'nosuch'"),
    ({"latent_dim": 0}, r"latent_dim: expected a positive width"),
    ({"ppo": 3}, r"ppo: expected a mapping, got 3"),
    ({"ppo.lr.x": 1}, r"override ppo.lr.x=1: ppo.lr is a setting, not a section"),
])
def test_a_bad_key_or_type_is_one_line_naming_it(override, message):
    with pytest.raises(TrainError, match=message) as e:
        Preset.load("quickstart", override)
    assert "\n" not in str(e.value)


def test_the_cli_reports_a_bad_override_in_one_line(tmp_path, capsys):
    from fold_warp.cli import main

    run = tmp_path / "r"
    assert main(["train", "imitator", "--hand", "xhand", "--task", TASK, "--root", str(tmp_path), "--run-dir",
                 str(run), "--device", "cpu", "ppo.lrr=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err and "ppo.lrr" in err
    assert not run.exists()


def _untyped_record(overrides: dict) -> dict:
    """config.yaml's preset as runs started before the typed preset wrote it: the YAML with its
    overrides applied, the latent width under `encoder` (so was its override), no `voc` section."""
    raw = load_preset("quickstart")
    raw.pop("voc")
    raw["encoder"]["latent_dim"] = raw.pop("latent_dim")
    return apply_overrides(raw, {("encoder.latent_dim" if k == "latent_dim" else k): v for k, v in overrides.items()})


def test_the_run_record_reads_back():
    p = Preset.load("quickstart", {"ppo.hidden": [32, 32], "latent_dim": 32, "env.imitation_points": "keypoints"})
    rec = yaml.safe_load(yaml.safe_dump(json_safe(p.to_dict())))
    assert Preset.from_record(rec) == p
    # every budget key recorded
    assert set(rec["epochs"]) == {"imitator", "encoder", "residual", "baseline", "chord", "chord-fold"}
    assert rec["voc"]["kp"] == 80.0 and rec["field"]["solver"] == "warp"  # defaults recorded too
    assert Preset.from_record(_untyped_record({"ppo.hidden": [32, 32]})) == Preset.load("quickstart",
                                                                                      {"ppo.hidden": [32, 32]})


def _small_field_dataset(scene, clip, ref, samples_per_step, threshold=None, seed=0, progress=False):
    """8 random field samples on the scene's anchors (the real dataset takes minutes on a CPU)."""
    rng = np.random.default_rng(seed)
    part = np.asarray(scene.anchors.part, dtype=np.int64)
    n, N = 8, len(part)
    nrm = rng.normal(size=(n, N, 3))
    active = rng.uniform(size=(n, N)) < 0.3
    force = rng.normal(0, 5, (n, N, 3)) * active[..., None]
    return {"pos": rng.normal(0, 0.05, (n, N, 3)).astype(np.float32),
            "normal": (nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)).astype(np.float32),
            "force": force.astype(np.float32), "active": active, "part": part,
            "gen": rng.normal(0, 5, (n, 7)).astype(np.float32), "step": np.arange(n)}


@pytest.fixture(scope="module", params=[pytest.param("small", id="small-dataset"),
                                        pytest.param("real", id="real-dataset", marks=pytest.mark.slow)])
def latent32(request, synth_root, tmp_path_factory):
    """imitator -> encoder -> residual with a 32-d field latent (tiny: 4 worlds, 1 epoch each); the
    encoder stage on 8 random field samples, or (slow) on its real dataset."""
    from fold_warp.field import dataset
    from fold_warp.train import TrainConfig, train

    base = tmp_path_factory.mktemp("latent32")
    kw = dict(hand="xhand", task=TASK, root=str(synth_root), device="cpu",
              overrides={"ppo.num_envs": 4, "ppo.minibatch": 32, "ppo.mini_epochs": 1, "ppo.hidden": [32, 32],
                         "checkpoint_every": 1, "bc_warmstart_steps": 20, "encoder.samples_per_step": 1,
                         "latent_dim": 32})
    with pytest.MonkeyPatch.context() as mp:
        if request.param == "small":
            mp.setattr(dataset, "build_field_dataset", _small_field_dataset)
        for st in ("imitator", "encoder", "residual"):
            train(st, TrainConfig(run_dir=str(base / st), epochs=1, **kw), progress=False)
    return base, kw


def test_one_latent_dim_for_encoder_env_policy_and_evaluation(latent32):
    import warp as wp

    from fold_warp.eval.evaluate import eval_env, evaluate
    from fold_warp.field.encoder import field_latent_fn
    from fold_warp.rl.checkpoint import load_encoder, load_run_policy
    from fold_warp.rl.setup import TrainConfig, setup_run

    base, kw = latent32
    enc = load_encoder(base / "encoder" / "encoder.pt")
    assert enc.latent_dim == 32 and enc.head[-1].out_features == 32  # the encoder stage trained a 32-d one
    policy, _ = load_run_policy(base / "residual")
    imit_dim = int(torch.load(base / "imitator" / "checkpoints" / "policy.pt", weights_only=False)["obs_dim"])
    assert policy.latent_dim == 32 and policy.native_dim == imit_dim
    assert policy.norm.mean.shape[0] == imit_dim + 32  # the residual actor's input: native + latent
    cfg = yaml.safe_load((base / "residual" / "config.yaml").read_text())
    assert cfg["preset"]["latent_dim"] == 32 and "latent_dim" not in cfg["preset"]["encoder"]
    # the evaluation environment: 32 latent columns, filled by the encoder from the start state's field
    scene, clip, ref = setup_run(TrainConfig(run_dir=str(base / "residual"), **kw), "residual")
    env = eval_env(scene, clip, ref, 1, "cpu", "residual", cfg["preset"])
    assert env.obs_dim == imit_dim + 32
    env.latent_fn = field_latent_fn(enc)
    with wp.ScopedDevice(env.device):
        obs = env.refresh_latent()
    assert obs.shape[1] == imit_dim + 32 and float(obs[:, -32:].abs().max()) > 0
    res = evaluate(base / "residual", episodes=1, device="cpu", steps=6)
    rep = res["replay"]
    assert rep["available"] and "inside the residual policy" in rep["source"]
    # one critic-only epoch (quickstart critic_warmup_epochs: 1) leaves the residual output at zero: the
    # policy is exactly its imitator on the native columns, so its rollout is the replay's
    for k in ("sr", "pos_cm", "rot_deg", "joint_deg", "keypoint_cm"):
        assert res["aggregate"][k] == rep["aggregate"][k], k


def test_an_encoder_of_another_width_is_refused(latent32, tmp_path):
    from fold_warp.train import TrainConfig, train

    base, kw = latent32
    ov = {**kw["overrides"], "latent_dim": 16}
    with pytest.raises(TrainError, match=r"gives 32-d latents, the preset's latent_dim is 16"):
        train("residual", TrainConfig(run_dir=str(tmp_path / "residual"), epochs=1, imitator_run=str(base / "imitator"),
                                      encoder_run=str(base / "encoder"), **{**kw, "overrides": ov}), progress=False)


def test_a_run_recorded_before_the_typed_preset_resumes_with_equal_settings(latent32, tmp_path, caplog):
    """The imitator run's config.yaml rewritten as the untyped record: a resume with the same
    settings finds nothing changed (finished: nothing to do); a changed one names the key."""
    import shutil

    from fold_warp.train import TrainConfig, train
    from fold_warp.errors import ConfigMismatchError

    base, kw = latent32
    run = shutil.copytree(base / "imitator", tmp_path / "imitator")
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    cfg.pop("preset_version")
    cfg["preset"] = _untyped_record(kw["overrides"])
    assert cfg["preset"]["encoder"]["latent_dim"] == 32 and "voc" not in cfg["preset"]
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    caplog.set_level("INFO", logger="fold_warp")
    summary = train("imitator", TrainConfig(run_dir=str(run), epochs=1, **kw), resume=True, progress=False)
    assert "nothing to do" in caplog.text and summary["epochs"] == 1  # logged (the CLI prints it on stderr)
    ov = {**kw["overrides"], "ppo.lr": 1e-3}
    with pytest.raises(ConfigMismatchError, match=r"ppo.lr 0.0003 -> 0.001") as e:
        train("imitator", TrainConfig(run_dir=str(run), epochs=1, **{**kw, "overrides": ov}), resume=True,
              progress=False)
    assert "\n" not in str(e.value) and "voc." not in str(e.value)
