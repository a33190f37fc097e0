"""Issue 27, items 5 and 6. DexMachina's ADD-AUC in the aggregates, the report and metrics.csv,
checked against analytic poses (a pure offset of d: every point's ADD is d, so the accuracy curve
steps from 0 to 1 at d); an eval.json written before it was aggregated still reads, blank there. The
command line's papercuts: `--json` output is only JSON (Warp's banner kept off stdout), the whole
description in `--help`, `--version`, `env check --full-clip` / the clamp note / its cache outside
the working directory, and an unknown task naming where a task of one's own goes."""

import csv
import inspect
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from fold_warp.eval.metrics import (ADD_AUC_THRESHOLDS, CHORD_KEYS, HAND_KEYS, KEYS, add_auc, add_auc_mean,
                                    aggregate)

RNG = np.random.default_rng(27)
# subprocesses import this checkout's fold_warp, whatever the working directory
CHECKOUT_ENV = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}


def _unit_quats(T):
    q = RNG.normal(size=(T, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _parts(n=200):
    """Canonical points of two parts; the top's at 0.1 m from the hinge axis (z through the origin)."""
    phi, z = RNG.uniform(0, 2 * np.pi, n), RNG.uniform(-0.05, 0.05, n)
    return {"top": np.stack([0.1 * np.cos(phi), 0.1 * np.sin(phi), z], 1), "bottom": RNG.normal(0, 0.05, (n, 3))}


def _moving(T=40):
    """A reference trajectory: moving, turning, the lid opening."""
    pos = np.cumsum(RNG.normal(0, 0.01, (T, 3)), 0)
    return pos, _unit_quats(T), np.linspace(0.0, 1.2, T)


def _offset(pos, d):
    """`pos` moved by d (m) in a random direction on every frame: a pure translation of the object."""
    u = RNG.normal(size=pos.shape)
    return pos + d * u / np.linalg.norm(u, axis=1, keepdims=True)


# ---------------------------------------------------------------- ADD-AUC on analytic poses
def test_the_thresholds_are_dexmachinas_one_to_nine_centimetres():
    assert np.allclose(ADD_AUC_THRESHOLDS, [0.01 * k for k in range(1, 10)])


@pytest.mark.parametrize("d", [0.0, 0.005, 0.025, 0.055, 0.085, 0.12])
def test_a_pure_offset_of_d_steps_the_accuracy_at_d(d):
    parts = _parts()
    p, q, a = _moving()
    got = add_auc(parts, _offset(p, d), q, a, p, q, a)
    # every point of every part is d away on every frame: accuracy 0 at thresholds <= d, 1 above, so the
    # AUC is the share of the nine thresholds 1..9 cm that lie above d
    want = sum(1 for k in range(1, 10) if 0.01 * k > d) / 9
    assert got == pytest.approx({"top": want, "bottom": want}, abs=1e-12)
    assert add_auc_mean(got) == pytest.approx(want, abs=1e-12)
    # on a fine threshold range (0, t_max], the step's area: (t_max - d) / t_max
    fine = np.linspace(0.0, 0.1, 10001)[1:]
    cont = add_auc(parts, _offset(p, d), q, a, p, q, a, thresholds=fine)
    assert cont["top"] == pytest.approx(max(0.1 - d, 0.0) / 0.1, abs=2e-4)


def test_a_lid_turned_too_far_moves_the_top_only_and_the_rollout_is_the_mean_over_parts():
    parts = _parts()
    p, q, a = _moving()
    da = 2 * np.arcsin(0.035 / (2 * 0.1))  # every top point (0.1 m from the hinge) moves a 3.5 cm chord
    got = add_auc(parts, p, q, a + da, p, q, a)
    assert got == pytest.approx({"top": 6 / 9, "bottom": 1.0}, abs=1e-12)  # 4..9 cm above 3.5 cm
    assert add_auc_mean(got) == pytest.approx((6 / 9 + 1.0) / 2)


def _arrays(rollouts):
    """`rollout`-like arrays (W, n, ...) from per-rollout (pos, quat, alpha); hand errors zero."""
    n = len(rollouts[0][0])
    arr = {"pos": np.stack([r[0] for r in rollouts]), "quat": np.stack([r[1] for r in rollouts]),
           "alpha": np.stack([r[2] for r in rollouts]), "contact": np.full((len(rollouts), n), 0.5)}
    arr.update({f"hand_{k}": np.zeros((len(rollouts), n)) for k in HAND_KEYS})
    return arr


def test_score_aggregates_add_auc_as_the_mean_over_rollouts_of_the_mean_over_parts():
    from fold_warp.eval.evaluate import score

    parts = _parts()
    P, Q, A = _moving(41)
    clip = SimpleNamespace(object_pos=P, object_quat=Q, articulation=A)
    rp, rq, ra = P[1:], Q[1:], A[1:]  # score compares post-action frames 1..n
    da = 2 * np.arcsin(0.035 / 0.2)
    arr = _arrays([(_offset(rp, 0.025), rq, ra), (rp, rq, ra + da)])
    rollouts, agg, _ = score(arr, clip, parts)
    assert rollouts[0]["add_auc"] == pytest.approx({"top": 7 / 9, "bottom": 7 / 9})  # eval.json keeps the parts
    assert rollouts[1]["add_auc"] == pytest.approx({"top": 6 / 9, "bottom": 1.0})
    assert agg["add_auc"] == pytest.approx((7 / 9 + (6 / 9 + 1.0) / 2) / 2)
    assert "add_auc" in KEYS and "add_auc" in CHORD_KEYS and KEYS.index("add_auc") == KEYS.index("sr") + 1


def test_macro_averages_of_add_auc_leave_out_what_some_cells_lack():
    new = {"hand": "allegro", "task": "box", "method": "fold", "sr": 0.9, "add_auc": 0.8}
    old = {"hand": "allegro", "task": "mixer", "method": "fold", "sr": 0.5}  # an eval.json before ADD-AUC
    other = {"hand": "inspire", "task": "box", "method": "fold", "sr": 0.7, "add_auc": 0.6}
    agg = aggregate([new, old, other])
    assert agg["per_hand"]["fold"]["allegro"] == {"sr": pytest.approx(0.7)}  # no ADD-AUC over half its cells
    assert agg["per_hand"]["fold"]["inspire"]["add_auc"] == pytest.approx(0.6)
    assert "add_auc" not in agg["overall"]["fold"] and agg["overall"]["fold"]["sr"] == pytest.approx(0.7)


# ---------------------------------------------------------------- the report
OLD_KEYS = ("sr", "pos_cm", "rot_deg", "joint_deg", "contact_mean")  # eval.json's metrics before ADD-AUC


def _eval_json(run: Path, method, task, agg, replay=None, keys=KEYS):
    run.mkdir(parents=True)
    e = {"run": str(run), "method": method, "hand": "allegro", "task": task, "metrics": list(keys),
         "rollouts": [], "aggregate": agg}
    if replay is not None:
        e["replay"] = replay
    (run / "eval.json").write_text(json.dumps(e))
    np.savez(run / "eval_frames.npz", pos_err_m=np.zeros((1, 5)), rot_err_deg=np.zeros((1, 5)), rate_hz=60.0)


def test_report_shows_add_auc_beside_sr_and_a_blank_for_an_old_eval_json(tmp_path):
    from fold_warp.eval.report import report

    base = {"sr": 0.5, "pos_cm": 3.0, "rot_deg": 4.0, "joint_deg": 5.0, "contact_mean": 0.25}
    rep = {"method": "replay", "available": True, "source": "the sibling imitator run",
           "aggregate": {**base, "sr": 0.25, "add_auc": 0.625}}
    _eval_json(tmp_path / "new", "residual", "box", {**base, "add_auc": 0.875}, rep)
    _eval_json(tmp_path / "old", "baseline", "box", base, {**rep, "aggregate": {**base, "sr": 0.25}}, OLD_KEYS)
    res = report([tmp_path / "new", tmp_path / "old"], tmp_path / "rep")
    assert res["notes"] == []  # the old replay without ADD-AUC is the same replay, not a differing one
    md = (tmp_path / "rep" / "report.md").read_text()
    heads = [ln for ln in md.splitlines() if ln.startswith("| method")]
    assert heads and all("| SR | ADD-AUC | Pos. (cm) |" in h for h in heads[:2])
    obj = md.split("## Object tracking per hand and task")[1].split("## Macro")[0]
    rows = {ln.split(" | ")[0][2:]: ln for ln in obj.splitlines() if ln.startswith("| ") and "method" not in ln}
    assert "| 0.500 | 0.875 | 3.000 |" in rows["residual"]
    assert "| 0.500 |  | 3.000 |" in rows["baseline"]  # old eval.json: blank
    assert "| 0.250 | 0.625 | 3.000 |" in rows["replay"]  # the first (new) run's replay
    macro = md.split("## Macro averages (methods x hands)")[1].split("## ")[0]
    mrows = [ln for ln in macro.splitlines() if ln.startswith("| baseline") or ln.startswith("| residual")]
    assert any(r.startswith("| residual | all | 0.500 | 0.875 |") for r in mrows)
    assert any(r.startswith("| baseline | all | 0.500 |  |") for r in mrows)
    assert res["aggregate"]["overall"]["residual"]["add_auc"] == pytest.approx(0.875)
    with open(tmp_path / "rep" / "metrics.csv") as f:
        table = {(r["method"], r["task"]): r for r in csv.DictReader(f)}
    header = open(tmp_path / "rep" / "metrics.csv").readline().strip().split(",")
    assert header[3:5] == ["sr", "add_auc"]
    assert float(table[("residual", "box")]["add_auc"]) == pytest.approx(0.875)
    assert float(table[("residual", "all")]["add_auc"]) == pytest.approx(0.875)
    assert table[("baseline", "box")]["add_auc"] == "" and table[("baseline", "all")]["add_auc"] == ""


# ---------------------------------------------------------------- the command line
def test_json_output_is_only_json_warp_banner_kept_off_stdout(tmp_path):
    """A fresh process, as a user runs it: the command starts Warp the way `evaluate` does (a device
    scope on the CPU, which prints Warp's banner at its default log level) and prints its JSON."""
    stub = ("import sys, json, fold_warp.cli as c\n"
            "def fake(args):\n"
            "    import warp as wp\n"
            "    with wp.ScopedDevice('cpu'):\n"
            "        print(json.dumps({'ok': True, 'json': args.json}))\n"
            "c.cmd_evaluate = fake\n"
            "sys.exit(c.main(sys.argv[1:]))\n")
    for argv in (["evaluate", "--run-dir", "r", "--device", "cpu", "--json"], ["evaluate", "--run-dir", "r", "--json"]):
        p = subprocess.run([sys.executable, "-c", stub, *argv], capture_output=True, text=True, cwd=tmp_path,
                           env=CHECKOUT_ENV, timeout=120)
        assert p.returncode == 0, p.stderr
        assert json.loads(p.stdout) == {"ok": True, "json": True}, p.stdout


def test_help_gives_the_whole_description_and_version_the_package_version():
    import tomllib

    import fold_warp
    from fold_warp import cli

    def run(*argv):
        return subprocess.run([sys.executable, "-m", "fold_warp.cli", *argv], capture_output=True, text=True,
                              env=CHECKOUT_ENV, timeout=60)

    p = run("--help")
    assert p.returncode == 0
    desc = cli.build_parser().description
    assert desc.endswith("with exit code 2.") and " ".join(desc.split()) in " ".join(p.stdout.split())
    p = run("--version")
    pyproject = tomllib.loads((Path(cli.__file__).resolve().parent.parent / "pyproject.toml").read_text())
    assert p.returncode == 0 and p.stdout.strip() == f"fold-warp {fold_warp.__version__}"
    assert fold_warp.__version__ == pyproject["project"]["version"]


@pytest.fixture
def fake_env_check(monkeypatch):
    """env_check replaced: records its arguments by name, runs min(steps, 98) steps (a 100-step clip)."""
    import fold_warp.env.check as check

    sig, calls = inspect.signature(check.env_check), []

    def fake(*a, **kw):
        b = sig.bind(*a, **kw)
        b.apply_defaults()
        calls.append(dict(b.arguments))
        steps = b.arguments["steps"]
        return {"steps": 98 if steps is None else min(steps, 98), "voc_pos_err_cm": 0.1}

    monkeypatch.setattr(check, "env_check", fake)
    return calls


ENV_CHECK = ["env", "check", "--task", "box-30-230-s01-use_01", "--device", "cpu", "--json"]


def test_env_check_full_clip_and_the_clamp_note(fake_env_check, capsys, tmp_path, monkeypatch):
    from fold_warp.cli import main

    monkeypatch.setenv("FOLD_WARP_CACHE", str(tmp_path / "cache"))
    assert main(ENV_CHECK + ["--full-clip"]) == 0
    out, err = capsys.readouterr()
    assert fake_env_check[-1]["steps"] is None and json.loads(out)["steps"] == 98 and err == ""  # None: the clip
    assert main(ENV_CHECK + ["--steps", "100000"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["steps"] == 98  # stdout stays JSON; the note goes to stderr, one line
    assert len(err.strip().splitlines()) == 1 and "--steps 100000" in err and "ran 98" in err
    assert "--full-clip" in err
    assert main(ENV_CHECK + ["--steps", "20"]) == 0
    out, err = capsys.readouterr()
    assert fake_env_check[-1]["steps"] == 20 and err == ""
    with pytest.raises(SystemExit) as e:
        main(ENV_CHECK + ["--steps", "20", "--full-clip"])
    assert e.value.code == 2


def test_env_check_caches_under_the_user_cache_not_the_working_directory(fake_env_check, capsys, tmp_path,
                                                                         monkeypatch):
    from fold_warp.cli import main

    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("FOLD_WARP_CACHE", str(tmp_path / "cache"))
    from fold_warp.env.check import reference_cache

    assert main(ENV_CHECK) == 0
    assert reference_cache(fake_env_check[-1]["cache_dir"]) == tmp_path / "cache" / "references"
    assert main(ENV_CHECK + ["--cache-dir", str(tmp_path / "mine")]) == 0
    assert reference_cache(fake_env_check[-1]["cache_dir"]) == tmp_path / "mine"
    assert list(work.iterdir()) == []
    capsys.readouterr()


def test_unknown_task_says_where_a_task_of_ones_own_goes():
    from fold_warp.data.tasks import load_task
    from fold_warp.errors import DataError
    from fold_warp.paths import configs_dir

    with pytest.raises(DataError) as e:
        load_task("boxx-30")
    msg = str(e.value)
    assert str(configs_dir()) not in msg  # not the installed package's folder
    assert "fold-warp demo tasks" in msg and "--task my_task.yaml" in msg and "box-30-230-s01-use_01" in msg
