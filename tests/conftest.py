"""Test session set-up: choose the headless GL backend before any test module imports mujoco."""

import sim  # noqa: F401  (sim.gl.configure() sets MUJOCO_GL before mujoco is imported)
