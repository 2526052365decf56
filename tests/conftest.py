"""Test session set-up: choose the headless GL backend before any test module imports mujoco."""

from sim import gl

gl.configure()  # test modules may import mujoco before any simulator module does


import pytest  # noqa: E402


@pytest.fixture(scope="session")
def panda40(tmp_path_factory: pytest.TempPathFactory):
    """A fresh 40-sample Panda dataset (combination preset), generated once per session:
    the replay, split and export tests read it."""
    from datagen.jobs import run_job
    from datagen.sample import make_spec

    out = tmp_path_factory.mktemp("panda40") / "combination40.h5"
    spec = make_spec(scene="panda", preset="combination", n=40, seed=18)
    run_job(spec, out, workers=2, progress=False)
    return out
