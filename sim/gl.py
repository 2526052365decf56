"""Headless OpenGL backend selection for MuJoCo rendering.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is first imported, so the backend must be
chosen before that. :func:`select_gl_backend` is a pure function of the environment and of
which libraries load (both injectable, so it is tested without a GPU or display);
:func:`configure` applies it to ``os.environ``; :mod:`sim._mujoco` calls it just before the
first ``import mujoco`` of a simulator module (the physics and render path).

Order: an explicit ``MUJOCO_GL`` wins; otherwise EGL (works headless with Mesa), then
OSMesa (needs Debian's ``libosmesa6``), then GLFW only when a ``DISPLAY`` is set.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from collections.abc import Callable, Mapping
from typing import Any

from sim.errors import RenderBackendError

BACKENDS = ("egl", "osmesa", "glfw")
_LIBS = {"egl": ("EGL",), "osmesa": ("OSMesa",), "glfw": ("glfw", "GL")}
_FIX = (
    "Install an OpenGL backend: EGL ships with Mesa (Debian: `apt-get install libegl1 "
    "libgl1-mesa-dri`), OSMesa is `apt-get install libosmesa6`; then set MUJOCO_GL=egl "
    "or MUJOCO_GL=osmesa."
)


def library_loads(backend: str) -> bool:
    """True when the shared library a backend needs can be found and loaded."""
    for name in _LIBS[backend]:
        path = ctypes.util.find_library(name)
        if path is None:
            return False
        try:
            ctypes.CDLL(path)
        except OSError:
            return False
    return True


def select_gl_backend(
    env: Mapping[str, str], loads: Callable[[str], bool] = library_loads
) -> str:
    """Choose the MuJoCo GL backend for environment ``env``.

    Raises:
        RenderBackendError: ``MUJOCO_GL`` names an unknown or unloadable backend, or no
            backend loads; the message says what to install.
    """
    requested = env.get("MUJOCO_GL", "").strip().lower()
    if requested in ("disable", "disabled", "off", "false", "0"):
        return requested
    if requested:
        if requested not in BACKENDS:
            raise RenderBackendError(
                f"MUJOCO_GL={requested!r} is not a backend f2f supports; use one of {BACKENDS}."
            )
        if not loads(requested):
            raise RenderBackendError(
                f"MUJOCO_GL={requested} was requested but does not load. {_FIX}"
            )
        return requested
    for backend in ("egl", "osmesa"):
        if loads(backend):
            return backend
    if env.get("DISPLAY") and loads("glfw"):
        return "glfw"
    raise RenderBackendError(f"No headless OpenGL backend found (tried EGL, OSMesa). {_FIX}")


_ERROR_VAR = "F2F_GL_ERROR"  # carries a deferred backend error to child processes too


def configure(
    env: dict[str, str] | None = None, loads: Callable[[str], bool] = library_loads
) -> str:
    """Select a backend and write it to ``env`` (default ``os.environ``) for MuJoCo.

    Safe to call twice. A failure is deferred so that non-rendering code (physics, IK,
    planning) still works without a GL library: MuJoCo's GL import is disabled
    (``MUJOCO_GL=disable``, so ``import mujoco`` cannot crash on a missing library) and the
    error, with its fix, is raised by :func:`make_renderer`.
    """
    target: Any = os.environ if env is None else env
    try:
        backend = select_gl_backend(target, loads)
    except RenderBackendError as e:
        target[_ERROR_VAR] = str(e)
        target["MUJOCO_GL"] = "disable"
        return ""
    if backend in ("disable", "disabled", "off", "false", "0") and target.get(_ERROR_VAR):
        return ""  # an earlier configure (maybe in a parent process) deferred an error
    target.pop(_ERROR_VAR, None)
    target["MUJOCO_GL"] = backend
    if backend in ("egl", "osmesa"):
        target.setdefault("PYOPENGL_PLATFORM", backend)
    return backend


def deferred_error(env: Mapping[str, str] | None = None) -> RenderBackendError | None:
    """The backend error :func:`configure` deferred, if any."""
    msg = (os.environ if env is None else env).get(_ERROR_VAR)
    return RenderBackendError(msg) if msg else None


def make_renderer(model: Any, height: int, width: int) -> Any:
    """Create a ``mujoco.Renderer``; turn backend failures into :class:`RenderBackendError`."""
    from sim._mujoco import mujoco

    err = deferred_error()
    if err is not None:
        raise err
    select_gl_backend(os.environ)  # raises with the fix when nothing loads
    try:
        return mujoco.Renderer(model, height=height, width=width)
    except (ImportError, OSError, RuntimeError, AttributeError) as e:
        if "framebuffer" in str(e).lower() or "offwidth" in str(e).lower():
            raise  # a size problem, not a backend problem: the model's message is the fix
        raise RenderBackendError(
            f"MuJoCo could not open an OpenGL context with MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL', '')!r}: {e}. {_FIX}"
        ) from e


def renderer_info() -> dict[str, str]:
    """The GL backend and the renderer strings of a real (1x1, offscreen) context.

    ``{"gl_backend", "gl_renderer", "gl_version", "gl_vendor"}``: what rendered a dataset's
    images (Mesa llvmpipe and a GPU driver rasterize differently). Creating the context
    costs tens of milliseconds; the strings are ``"unavailable: <reason>"`` when no context
    opens, so provenance never stops a job.
    """
    keys = ("gl_renderer", "gl_version", "gl_vendor")
    try:
        from sim._mujoco import mujoco  # chooses the backend first, as every simulator does
    except RenderBackendError as e:
        return {"gl_backend": os.environ.get("MUJOCO_GL", ""),
                **{k: f"unavailable: {e}" for k in keys}}
    backend = os.environ.get("MUJOCO_GL", "")
    info = {"gl_backend": backend}
    err = deferred_error()
    if err is not None or backend in ("", "disable", "disabled", "off", "false", "0"):
        return {**info, **{k: f"unavailable: {err or 'rendering disabled'}" for k in keys}}
    try:
        from OpenGL import GL

        ctx = mujoco.GLContext(1, 1)
        try:
            ctx.make_current()
            for key, name in zip(keys, (GL.GL_RENDERER, GL.GL_VERSION, GL.GL_VENDOR)):
                raw = GL.glGetString(name)
                info[key] = raw.decode(errors="replace") if raw else "unknown"
        finally:
            ctx.free()
    except Exception as e:  # any GL failure: provenance says so instead of stopping the job
        return {**info, **{k: f"unavailable: {type(e).__name__}: {e}" for k in keys}}
    return info
