"""Packaging: the installed `fold_warp.kernels` mapping and the dependency pins."""

import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest
from packaging.requirements import Requirement  # a dependency of pytest
from packaging.version import Version

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parent.parent


def test_kernels_are_installed_as_fold_warp_kernels(tmp_path):
    """pyproject's package-dir maps the top-level kernels/ to fold_warp.kernels (an editable install
    covers a source checkout), with no import hook of the package's own; also from another folder."""
    import fold_warp
    import fold_warp.kernels.types

    assert not hasattr(fold_warp, "_map_source_kernels")
    assert Path(fold_warp.kernels.types.__file__).resolve() == ROOT / "kernels" / "types.py"
    out = subprocess.run([sys.executable, "-c", "import fold_warp.kernels as k; print(k.__file__)"], cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert Path(out.stdout.strip()).resolve() == ROOT / "kernels" / "__init__.py"


def test_simulator_pins_are_bounded_and_match_the_installed_versions():
    """mujoco, mujoco-warp and warp-lang are pinned to a minor series (kernels/rewards.py uses
    mujoco_warp._src internals) that holds the versions installed here, the ones the tests run with."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    reqs = {Requirement(d).name: Requirement(d) for d in deps}
    for name in ("mujoco", "mujoco-warp", "warp-lang"):
        spec = reqs[name].specifier
        uppers = [Version(s.version) for s in spec if s.operator == "<"]
        assert len(uppers) == 1, f"{name}: needs an upper bound, got {spec}"
        assert spec.contains(version(name)), f"{name} {version(name)} installed, pyproject allows {spec}"
        lower = min(Version(s.version) for s in spec if s.operator == ">=")
        assert uppers[0] == Version(f"{lower.major}.{lower.minor + 1}"), f"{name}: one minor series, got {spec}"
