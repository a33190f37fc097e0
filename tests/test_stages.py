"""The table of training stages (rl/stages.py): every stage's facts, the rules a row must keep, and a
new stage added as one row trains and evaluates through the same code."""

import json
import subprocess
import sys

import pytest

from fold_warp.rl.preset import Preset
from fold_warp.rl.stages import METHODS, STAGES, Stage, budget_keys, get_stage

# name: (trainer, mode, rewards, field, voc, latent, policy, inputs, budget key) under the default preset
EXPECTED = {
    "imitator": ("ppo", "imitator", "fold", False, False, "none", "actor_critic", (), "imitator"),
    "encoder": ("encoder", None, "fold", False, False, "none", "actor_critic", (), "encoder"),
    "residual": ("ppo", "residual", "fold", True, True, "encoder", "residual", ("imitator", "encoder"), "residual"),
    "baseline": ("ppo", "baseline", "dexmachina", True, True, "none", "actor_critic", (), "baseline"),
    "residual-novoc": ("ppo", "residual", "fold", True, False, "encoder", "residual", ("imitator", "encoder"),
                       "residual"),
    "residual-nofield": ("ppo", "residual", "fold", False, True, "zeros", "residual", ("imitator",), "residual"),
    "chord": ("ppo", "baseline", "chord", False, True, "none", "actor_critic", (), "chord"),
    "chord-fold": ("ppo", "baseline", "chord", True, True, "encoder", "actor_critic", ("encoder",), "chord-fold"),
}


def test_every_stage_row():
    p = Preset()
    assert list(STAGES) == list(EXPECTED)
    for name, want in EXPECTED.items():
        s = STAGES[name]
        got = (s.trainer, s.mode, s.rewards, s.field, s.voc, s.latent_source(p), s.policy, s.inputs(p), s.budget_key)
        assert got == want, name
    assert budget_keys() == ("imitator", "encoder", "residual", "baseline", "chord", "chord-fold")
    assert STAGES["encoder"].default_epochs == 300 and Preset().epochs_for(STAGES["imitator"]) is None
    assert STAGES["imitator"].probe_mode == "baseline" and STAGES["residual"].probe_mode == "residual"
    assert {m: s.name for m, s in METHODS.items()} == {"fold": "residual", "dexmachina": "baseline",
                                                        "residual-novoc": "residual-novoc",
                                                        "residual-nofield": "residual-nofield", "chord": "chord",
                                                        "chord-fold": "chord-fold"}
    assert STAGES["residual"].chain(p) == ("imitator", "encoder", "residual")
    assert STAGES["chord-fold"].chain(p) == ("encoder", "chord-fold")  # no imitator
    assert {n for n, s in STAGES.items() if s.replay == "reference"} == {"chord", "chord-fold"}


def test_the_latent_switch_gives_the_baseline_the_encoder_latent():
    on = Preset(append_field_latent=True)
    b = STAGES["baseline"]
    assert b.latent_source(on) == "encoder" and b.inputs(on) == ("encoder",)
    assert STAGES["imitator"].latent_source(on) == "none"  # no switch on this row


def test_rows_that_cannot_work_are_refused():
    with pytest.raises(ValueError, match="latent 'zeros' or 'encoder'"):
        Stage("x", mode="residual", field=True, policy="residual")
    with pytest.raises(ValueError, match="reads the online field"):
        Stage("x", mode="residual", latent="encoder")
    with pytest.raises(ValueError, match="policy 'nope'"):
        Stage("x", mode="baseline", policy="nope")
    with pytest.raises(ValueError, match="replay 'zero'"):
        Stage("x", mode="baseline", replay="zero")
    with pytest.raises(ValueError, match="needs a FoldEnv mode"):
        Stage("x")
    with pytest.raises(Exception, match="expected one of imitator, encoder, residual"):
        get_stage("nosuch")


def test_the_table_imports_without_torch():
    """The CLI builds its parser from the table: importing it must stay light."""
    code = "import sys, fold_warp.rl.stages; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_a_new_stage_is_one_row(synth_root, tmp_path, monkeypatch):
    """The CHORD row (CHORD's rewards, fingers residual on the reference, no imitator, its own budget
    key): one row, then training, config.yaml, the budget from `epochs.chord` and the evaluation all
    follow it."""
    from fold_warp.eval.evaluate import evaluate
    from fold_warp.train import TrainConfig, train

    import fold_warp.env as E

    row = STAGES["chord"]
    made = []

    class Recorded(E.FoldEnv):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            made.append(self.config)

    monkeypatch.setattr(E, "FoldEnv", Recorded)
    assert "chord" in budget_keys() and row.inputs(Preset()) == ()
    run = tmp_path / "chord"
    ov = {"ppo.num_envs": 4, "ppo.minibatch": 32, "ppo.mini_epochs": 1, "ppo.hidden": [32, 32], "epochs.chord": 2}
    s = train("chord", TrainConfig(hand="xhand", task="ketchup-30-130-s01-use_01", root=str(synth_root),
                                   run_dir=str(run), device="cpu", overrides=ov), progress=False)
    assert s["stage"] == "chord" and s["epochs"] == 2  # the row's own budget key
    rows = [json.loads(x) for x in (run / "scalars.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and "field/active_anchors" not in rows[-1] and "voc/kp_upper" in rows[-1]
    res = evaluate(run, episodes=1, device="cpu", steps=4, replay=False)
    assert res["method"] == "chord" and res["frames"] == 4 and "object" not in res
    train_cfg, eval_cfg = made
    assert (train_cfg.mode, train_cfg.rewards, train_cfg.field) == ("baseline", "chord", False)
    assert train_cfg.random_start
    assert (eval_cfg.mode, eval_cfg.random_start, eval_cfg.early_termination) == ("baseline", False, False)
    for c in made:  # the row's env settings reach the training and the evaluation environment
        assert c.finger_action == "residual" and tuple(c.wrist_scale) == (0.05, 0.15) and not c.latent_in_obs
    assert all(v == v for k, v in res["aggregate"].items() if k in ("sr", "pos_cm"))  # finite
