"""GL backend selection is a pure function of the environment; tested with injected envs."""

import pytest

from sim.errors import RenderBackendError
from sim.gl import configure, deferred_error, select_gl_backend


def loads_only(*names):
    return lambda backend: backend in names


def test_explicit_backend_wins():
    assert select_gl_backend({"MUJOCO_GL": "osmesa"}, loads_only("egl", "osmesa")) == "osmesa"


def test_default_prefers_egl_then_osmesa():
    assert select_gl_backend({}, loads_only("egl", "osmesa")) == "egl"
    assert select_gl_backend({}, loads_only("osmesa")) == "osmesa"


def test_glfw_only_with_display():
    assert select_gl_backend({"DISPLAY": ":0"}, loads_only("glfw")) == "glfw"
    with pytest.raises(RenderBackendError):
        select_gl_backend({}, loads_only("glfw"))


def test_missing_backend_names_the_fix():
    with pytest.raises(RenderBackendError, match="apt-get install libosmesa6"):
        select_gl_backend({}, loads_only())
    with pytest.raises(RenderBackendError, match="does not load"):
        select_gl_backend({"MUJOCO_GL": "osmesa"}, loads_only("egl"))


def test_unknown_backend_is_rejected():
    with pytest.raises(RenderBackendError, match="not a backend"):
        select_gl_backend({"MUJOCO_GL": "vulkan"}, loads_only("egl"))


def test_disabled_is_respected():
    assert select_gl_backend({"MUJOCO_GL": "disable"}, loads_only()) == "disable"


def test_configure_writes_env_and_defers_failure():
    env: dict[str, str] = {}
    assert configure(env, loads_only("egl")) == "egl"
    assert env["MUJOCO_GL"] == "egl" and env["PYOPENGL_PLATFORM"] == "egl"
    empty: dict[str, str] = {}
    assert configure(empty, loads_only()) == ""  # physics-only use still works
    assert empty["MUJOCO_GL"] == "disable"  # so `import mujoco` cannot crash on a missing lib
    err = deferred_error(empty)
    assert err is not None and "libosmesa6" in str(err)
    # A child process inherits the deferred error rather than a silent "disable".
    assert configure(empty, loads_only("egl")) == "" and deferred_error(empty) is not None
    # An explicit request that does not load is deferred the same way.
    bad = {"MUJOCO_GL": "osmesa"}
    assert configure(bad, loads_only("egl")) == "" and "does not load" in str(deferred_error(bad))


def test_egl_loads_on_this_machine():
    # The project's documented default: Mesa EGL is present on a new machine.
    from sim.gl import library_loads

    assert library_loads("egl")
