import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def allegro_box():
    from fold_warp.sim.scene import build_scene

    return build_scene("allegro", "box")
