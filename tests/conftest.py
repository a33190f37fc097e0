import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def allegro_box():
    from fold_warp.sim.scene import build_scene

    return build_scene("allegro", "box")


@pytest.fixture(scope="session")
def synth_root(tmp_path_factory):
    """Every default synthetic sequence (all objects + the paper's extra ones), ARCTIC layout."""
    from fold_warp.data.synthetic import write_arctic

    root = tmp_path_factory.mktemp("synth")
    write_arctic(root, seed=0)
    return root
