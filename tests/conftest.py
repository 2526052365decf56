"""Test session set-up: choose the headless GL backend before any test module imports mujoco."""

from sim import gl

gl.configure()  # test modules may import mujoco before any simulator module does
