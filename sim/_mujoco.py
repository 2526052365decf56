"""``mujoco``, imported after a headless GL backend has been chosen for it.

MuJoCo binds its OpenGL backend when ``mujoco`` is first imported (it reads ``MUJOCO_GL``
then), so the choice (:func:`sim.gl.configure`) must come first. Every simulator module
that needs MuJoCo imports it from here (``from sim._mujoco import mujoco``): the GL library
is probed on the physics/render path only, never by ``import sim``, ``sim.errors`` or a
constants module. dm_control does the same inside its render package.
"""

import os

from sim import gl
from sim.errors import RenderBackendError

gl.configure()

try:  # mujoco opens the GL library named by MUJOCO_GL at import time
    import mujoco
except (ImportError, AttributeError, OSError) as e:
    gl.select_gl_backend(os.environ)  # raises RenderBackendError naming the fix
    raise RenderBackendError(
        f"importing mujoco failed with MUJOCO_GL={os.environ.get('MUJOCO_GL', '')!r}: {e}. "
        "Set MUJOCO_GL=egl (Mesa EGL: apt-get install libegl1 libgl1-mesa-dri) or install "
        "the library of the backend you named (OSMesa: apt-get install libosmesa6)."
    ) from e

__all__ = ["mujoco"]
