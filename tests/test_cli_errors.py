"""Bad input at the command line is one line `error: ...` with exit code 2, found before any work:
USD output paths, --frames / --worlds, a batch too large for the memory, a CUDA device that is not there."""

import argparse
import dataclasses
import resource
import time
from pathlib import Path

import numpy as np
import pytest

from fold_warp.cli import build_parser, main
from fold_warp.errors import FoldError, SimulationError


def run_cli(argv, capsys):
    """main(argv) in-process -> (exit code, the one stderr line); fails on a traceback or several lines."""
    rc = main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    return rc, lines[0]


def files_under(path: Path) -> list:
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def chain_model(n: int = 4):
    """A small dense-Jacobian model (nv = 6 + n <= 32): a free box and a hinge chain above a plane."""
    import mujoco

    chain = "".join(f'<body pos="0 0 0.05"><joint type="hinge" axis="1 0 0" range="-1 1"/>'
                    f'<geom type="capsule" size="0.01 0.02"/>' for _ in range(n)) + "</body>" * n
    return mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><geom type="plane" size="1 1 .1"/><body pos="0 0 0.1"><freejoint/>'
        f'<geom type="box" size=".05 .05 .05"/></body><body pos="0.3 0 0.1">{chain}</body></worldbody></mujoco>')


# ------------------------------------------------------------------ export-usd


@pytest.mark.parametrize("out", ["/proc/x.usda", "/proc/sub/x.usda"])
def test_export_usd_unwritable_out(out, tmp_path, capsys):
    rc, line = run_cli(["export-usd", "--run-dir", tmp_path / "run", "--out", out], capsys)
    assert rc == 2
    assert f"cannot write {out}" in line and "/proc" in line
    assert not Path(out).exists() and files_under(tmp_path) == []


@pytest.mark.parametrize("name", ["rollout.txt", "rollout", "rollout.usda.bak"])
def test_export_usd_out_without_usd_extension(name, tmp_path, capsys):
    rc, line = run_cli(["export-usd", "--run-dir", tmp_path / "run", "--out", tmp_path / "o" / name], capsys)
    assert rc == 2
    assert ".usda or .usd" in line and name in line
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("flag,value,says", [
    ("--frames", "5", "expected a:b"), ("--frames", "a:b", "expected a:b"), ("--frames", "1:2:3", "expected a:b"),
    ("--frames", "9:3", "0 <= a < b"), ("--frames=", "-1:3", "0 <= a < b"),
    ("--worlds", "x", "comma-separated world indices"), ("--worlds", "0,,1", "comma-separated world indices"),
    ("--worlds", "-1", "distinct world indices >= 0"), ("--worlds", "0,0", "distinct world indices >= 0"),
])
def test_export_usd_bad_frames_and_worlds(flag, value, says, tmp_path, capsys):
    opt = [flag + value] if flag.endswith("=") else [flag, value]  # --frames=-1:3: not an option to argparse
    rc, line = run_cli(["export-usd", "--run-dir", tmp_path / "run", "--out", tmp_path / "r.usda", *opt], capsys)
    assert rc == 2
    assert line.startswith(f"error: {flag.rstrip('=')} {value!r}: ") and says in line
    assert files_under(tmp_path) == []


def _tiny_rollout(W=2, T=3):
    m = chain_model(2)
    return m, list(range(1, m.nbody)), np.zeros((W, T, m.nbody, 3)), np.tile([1.0, 0, 0, 0], (W, T, m.nbody, 1))


def test_export_rollout_refuses_bad_paths_and_leaves_nothing(tmp_path):
    pytest.importorskip("pxr")
    from fold_warp.export.usd import export_rollout

    m, bodies, xpos, xquat = _tiny_rollout()
    (tmp_path / "dir.usda").mkdir()
    for out, says in (("/proc/x.usda", "not writable"), (tmp_path / "x.txt", ".usda or .usd"),
                      (tmp_path / "dir.usda", "is a folder")):
        with pytest.raises(FoldError, match=says):
            export_rollout(m, bodies, xpos, xquat, out, 60.0)
    with pytest.raises(FoldError, match="repeat"):
        export_rollout(m, bodies, xpos, xquat, tmp_path / "x.usda", 60.0, worlds=(1, 1))
    assert files_under(tmp_path) == ["dir.usda"]
    # a good path under folders still to be made: the stage and nothing else (no temporary file left)
    out = export_rollout(m, bodies, xpos, xquat, tmp_path / "a" / "b" / "R.USDA", 60.0, worlds=(0, 1))
    assert files_under(tmp_path) == ["a", "a/b", "a/b/R.USDA", "dir.usda"]
    from pxr import Usd

    assert Usd.Stage.Open(str(out)).GetPrimAtPath("/World/world_1").IsValid()


# ------------------------------------------------------------------ memory estimate


def _allocated_bytes(sim) -> int:
    """Bytes of every Warp array the BatchSim holds (MuJoCo-Warp Data + its own buffers)."""
    import warp as wp

    seen, total = set(), 0

    def walk(o):
        nonlocal total
        if isinstance(o, wp.array):
            if id(o) not in seen:
                seen.add(id(o))
                total += o.capacity
        elif dataclasses.is_dataclass(o) and not isinstance(o, type):
            for f in dataclasses.fields(o):
                walk(getattr(o, f.name))

    walk(sim.d)
    for v in vars(sim).values():
        walk(v)
    return total


@pytest.mark.parametrize("which", ["allegro_box", "dense_chain"])
def test_memory_estimate_matches_what_is_allocated(which, allegro_box):
    from fold_warp.sim.batch import BatchSim, estimate_batch_bytes

    if which == "allegro_box":
        model, home = allegro_box.model, allegro_box.home_qpos
    else:
        model = chain_model(20)
        home = model.qpos0
    for nworld, nconmax in ((3, 64), (5, 16)):
        sim = BatchSim(model, nworld, "cpu", nconmax=nconmax, home_qpos=home)
        real = _allocated_bytes(sim)
        est = estimate_batch_bytes(model, nworld, nconmax, sim.njmax)
        assert 1.0 <= est / real < 1.5, (which, nworld, nconmax, est, real)  # within 2x, and never below


@pytest.fixture()
def address_space_guard():
    """Cap this process's address space at its current size + 3 GB for the test: should the check ever
    regress, the allocation fails with MemoryError instead of swallowing the machine's RAM."""
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    vm_kb = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmSize:"))
    cap = vm_kb * 1024 + (3 << 30)
    resource.setrlimit(resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY else min(cap, hard), hard))
    yield
    resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def test_huge_nworld_is_refused_before_allocating(allegro_box, address_space_guard):
    from fold_warp.sim.batch import BatchSim, init_warp

    init_warp()
    import mujoco_warp  # noqa: F401  (imports out of the timing)

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t = time.perf_counter()
    with pytest.raises(SimulationError) as e:
        BatchSim(allegro_box.model, 10_000_000, "cpu", home_qpos=allegro_box.home_qpos)
    assert time.perf_counter() - t < 0.5
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 50_000  # kB: nothing allocated
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith("nworld 10000000: the batch needs about ") and "TB" in msg
    assert "of host RAM is available" in msg and "use at most about" in msg


def test_huge_nworld_cli(tmp_path, capsys, monkeypatch, address_space_guard):
    monkeypatch.chdir(tmp_path)
    t = time.perf_counter()
    rc, line = run_cli(["sim", "check", "--nworld", 10_000_000, "--steps", 1, "--device", "cpu"], capsys)
    assert rc == 2 and time.perf_counter() - t < 5
    assert line.startswith("error: nworld 10000000: the batch needs about ") and "host RAM" in line
    assert files_under(tmp_path) == []


def test_memory_check_can_be_skipped(allegro_box, monkeypatch):
    from fold_warp.sim.batch import check_batch_fits

    with pytest.raises(SimulationError):
        check_batch_fits(allegro_box.model, 10_000_000, 64, 307, "cpu")
    monkeypatch.setenv("FOLD_WARP_NO_MEMORY_CHECK", "1")
    assert check_batch_fits(allegro_box.model, 10_000_000, 64, 307, "cpu") > 10**12


# ------------------------------------------------------------------ --device checked first


def _device_commands():
    """(argv without --device, the command's function name) for every CLI command with --device."""
    out = []

    def walk(parser, path):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if subs:
            for name, p in subs[0].choices.items():
                walk(p, path + [name])
            return
        if not any("--device" in a.option_strings for a in parser._actions):
            return
        argv = list(path)
        for a in parser._actions:
            if not a.option_strings and a.choices:  # positional with choices (train STAGE)
                argv.append(sorted(a.choices)[0])
            elif a.option_strings and a.required:
                argv += [a.option_strings[0], "x"]
        out.append((argv, parser.get_default("func").__name__))

    walk(build_parser(), [])
    return out


DEVICE_COMMANDS = _device_commands()


def test_every_device_command_is_found():
    names = {" ".join(a[:2]) if a[0] in ("sim", "env", "profile") else a[0] for a, _ in DEVICE_COMMANDS}
    assert {"sim check", "env check", "train", "evaluate", "sweep", "profile field", "profile train",
            "quickstart"} <= names


def _cuda_available() -> bool:
    from fold_warp.sim.batch import init_warp

    return init_warp().is_cuda_available()


@pytest.mark.skipif(_cuda_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("argv,func", DEVICE_COMMANDS, ids=[" ".join(a[:2]) for a, _ in DEVICE_COMMANDS])
def test_cuda_without_cuda_fails_before_the_command_runs(argv, func, tmp_path, capsys, monkeypatch):
    import fold_warp.cli as cli

    monkeypatch.chdir(tmp_path)
    ran = []
    monkeypatch.setattr(cli, func, lambda args: ran.append(args))
    t = time.perf_counter()
    rc, line = run_cli(argv + ["--device", "cuda"], capsys)
    assert rc == 2 and time.perf_counter() - t < 5
    assert line.startswith("error: device 'cuda' requested but Warp sees no CUDA device on this machine")
    assert line.endswith("; use --device cpu")
    assert ran == [] and files_under(tmp_path) == []
    assert main(argv + ["--device", "cpu"]) == 0 and len(ran) == 1  # cpu passes the check


@pytest.mark.skipif(_cuda_available(), reason="this machine has CUDA")
def test_train_on_cuda_without_cuda_fails_before_loading(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    t = time.perf_counter()
    rc, line = run_cli(["train", "imitator", "--task", "box-30-230-s01-use_01", "--root", tmp_path / "no_demos",
                        "--run-dir", tmp_path / "run", "--device", "cuda:1"], capsys)
    assert rc == 2 and time.perf_counter() - t < 5
    assert "device 'cuda:1' requested but Warp sees no CUDA device" in line  # not the missing demo root
    assert files_under(tmp_path) == []


@pytest.mark.skipif(_cuda_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_whole_stderr_is_one_line(tmp_path):
    """As a user runs it: a fresh process, so also nothing that Warp itself prints on start."""
    import subprocess
    import sys

    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "fold_warp.cli", "env", "check", "--task", "box-30-230-s01-use_01",
                        "--root", str(tmp_path / "none"), "--device", "cuda"], capture_output=True, text=True,
                       cwd=tmp_path, timeout=60)
    assert p.returncode == 2 and time.perf_counter() - t < 8
    assert p.stdout == "" and p.stderr.splitlines() == [
        "error: device 'cuda' requested but Warp sees no CUDA device on this machine (no NVIDIA driver); "
        "use --device cpu"]
    assert files_under(tmp_path) == []


@pytest.mark.parametrize("device", ["gpu", "cuda0", "cuda:x", "CPU"])
def test_malformed_device_names(device, tmp_path, capsys, monkeypatch):
    import fold_warp.cli as cli

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(cli, "cmd_sim_check", lambda args: pytest.fail("ran"))
    rc, line = run_cli(["sim", "check", "--device", device], capsys)
    assert rc == 2 and line == f"error: device {device!r}: expected 'cpu', 'cuda' or 'cuda:N'"
