"""What a run's bytes depend on besides the code (the environment key), and the in-run
reference workload that timings are divided by.

Hashes of rendered images are comparable only between runs with the same OpenGL renderer,
the same versions of the packages that touch pixels or physics, and the same CPU
architecture; :func:`environment` records all of them and :func:`env_key` hashes them.
Timings are comparable as *ratios* to :func:`reference_cpu_s`, a fixed workload built from
the same libraries the suite exercises (MuJoCo physics and rendering, OpenCV, NumPy) but from
none of f2f's own code, so a change to f2f moves the case's time and not the reference.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import platform
import statistics
import sys
import time
from collections.abc import Iterator
from importlib import metadata
from typing import Any

import numpy as np

# Distributions whose version can change a rendered pixel, a physics step, a plan or a label.
HASH_PACKAGES = ("mujoco", "numpy", "opencv-python-headless", "mink", "daqp", "ompl", "scipy")
REPORT_PACKAGES = (*HASH_PACKAGES, "torch", "scikit-learn", "f2f")

_REF_XML = """
<mujoco model="f2f-regress-reference">
  <option timestep="0.002"/>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" castshadow="false"/>
    <geom type="plane" size="2 2 0.1" rgba="0.6 0.6 0.6 1"/>
    <camera name="cam" pos="0 -1.2 1.0" xyaxes="1 0 0 0 0.64 0.77"/>
    <body pos="0 0 0.5"><freejoint/><geom type="box" size="0.1 0.1 0.1" rgba="0.8 0.1 0.1 1"/>
    </body>
    <body pos="0.25 0 0.8"><freejoint/><geom type="sphere" size="0.08" rgba="0.1 0.2 0.8 1"/>
    </body>
    <body pos="-0.25 0.1 1.1"><freejoint/><geom type="cylinder" size="0.06 0.1"
      rgba="0.1 0.7 0.2 1"/></body>
  </worldbody>
</mujoco>
"""


@contextlib.contextmanager
def single_threaded() -> Iterator[None]:
    """OpenCV and the BLAS libraries on one thread while the suite runs.

    Their worker threads spin while they wait; on a loaded machine that spinning is charged
    as CPU time, which made the reference workload's CPU time vary 3-10x between calls.
    On one thread a sample's CPU time is its work. (Outputs do not depend on the thread
    count of these libraries' operations used here; every suite run uses the same setting.)
    """
    import cv2
    from threadpoolctl import threadpool_limits

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        with threadpool_limits(limits=1):
            yield
    finally:
        cv2.setNumThreads(before)


class _Reference:
    """The reference scene: a model, its data and a 240x320 renderer (built once per process)."""

    def __init__(self) -> None:
        from sim._mujoco import mujoco  # after the headless GL backend is chosen
        from sim.gl import make_renderer

        self.mujoco = mujoco
        self.model = mujoco.MjModel.from_xml_string(_REF_XML)
        self.data = mujoco.MjData(self.model)
        self.renderer = make_renderer(self.model, 240, 320)
        rng = np.random.default_rng(0)
        self.image = rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)
        self.mat = rng.standard_normal((160, 160))
        self.warm = False

    def work(self) -> None:
        import cv2

        m, d = self.model, self.data
        self.mujoco.mj_resetData(m, d)
        for _ in range(400):
            self.mujoco.mj_step(m, d)
        for _ in range(3):
            self.renderer.update_scene(d, camera="cam")
            self.renderer.render()
        hsv = cv2.cvtColor(cv2.blur(self.image, (9, 9)), cv2.COLOR_RGB2HSV)
        cv2.inRange(hsv, (0, 120, 50), (10, 255, 255))
        cv2.connectedComponentsWithStats(cv2.inRange(hsv, (100, 100, 50), (130, 255, 255)))
        for _ in range(4):
            np.linalg.solve(self.mat @ self.mat.T + np.eye(160), self.mat[:, 0])


@functools.lru_cache(maxsize=1)
def _reference() -> _Reference:
    return _Reference()


def reference_cpu_s(repeats: int = 2) -> float:
    """Median process CPU seconds of the reference workload (about 20-30 ms on one core of
    this project's CI machine).

    CPU time, not wall time: a process that waits for a core on a shared CI machine is not
    charged for the wait, and the suite's cases are timed the same way."""
    ref = _reference()
    if not ref.warm:
        ref.work()  # shader compilation and first-touch allocations
        ref.warm = True
    times = []
    for _ in range(repeats):
        c0 = time.process_time()
        ref.work()
        times.append(time.process_time() - c0)
    return float(statistics.median(times))


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


# CPU features that select a different SIMD code path in NumPy, MuJoCo, OpenCV or daqp, and
# with it different last bits of a float: a plan or a contact force, hence a label hash.
SIMD_FLAGS = ("sse4_2", "avx", "avx2", "fma", "f16c", "avx512f", "avx512dq", "avx512bw",
              "avx512vl", "avx512_vnni", "avx512_bf16", "avx512_fp16", "amx_tile", "asimd",
              "sve", "sve2")


def cpu() -> dict[str, Any]:
    """This machine's CPU model and its SIMD features (Linux: /proc/cpuinfo)."""
    model: str = platform.processor() or ""
    flags: set[str] = set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                name, _, value = line.partition(":")
                name = name.strip()
                if name == "model name" and not model:
                    model = value.strip()
                elif name in ("flags", "Features") and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    return {"model": model, "simd": sorted(flags.intersection(SIMD_FLAGS))}


@functools.lru_cache(maxsize=1)
def environment() -> dict[str, Any]:
    """The renderer, package versions, Python, CPU architecture and SIMD features of this
    process."""
    from sim.gl import renderer_info

    info = renderer_info()  # GL_RENDERER / GL_VERSION / GL_VENDOR of a real context
    gl = {"renderer": info.get("gl_renderer", ""), "version": info.get("gl_version", ""),
          "vendor": info.get("gl_vendor", ""), "backend": info.get("gl_backend", "")}
    return {
        "gl": gl,
        "packages": {d: _version(d) for d in REPORT_PACKAGES},
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu": cpu(),
        "platform": sys.platform,
    }


def env_key(env: dict[str, Any]) -> str:
    """Hash of what byte-identical images and labels need: renderer, versions in
    HASH_PACKAGES, CPU architecture and SIMD features (measured: the same code, versions and
    renderer on two x86_64 machines gave identical images and a different label hash on
    every Panda seed; a baseline without a ``cpu`` record never matches exactly)."""
    key = {"gl": env["gl"], "machine": env["machine"], "platform": env["platform"],
           "simd": env.get("cpu", {}).get("simd"),
           "packages": {d: env["packages"].get(d, "absent") for d in HASH_PACKAGES}}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def timing_key(env: dict[str, Any]) -> str:
    """What timing ratios need to be comparable: the renderer and the CPU architecture
    (a GPU renderer makes rendering nearly free, so every ratio moves)."""
    return f"{env['gl'].get('renderer', '')} | {env['machine']}"


def describe_difference(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """Human-readable differences between two environments (what broke hash equality)."""
    out = []
    for k in ("renderer", "version", "vendor"):
        if a["gl"].get(k) != b["gl"].get(k):
            out.append(f"GL {k}: {b['gl'].get(k)!r} -> {a['gl'].get(k)!r}")
    for d in HASH_PACKAGES:
        if a["packages"].get(d) != b["packages"].get(d):
            out.append(f"{d}: {b['packages'].get(d)} -> {a['packages'].get(d)}")
    for k in ("machine", "platform"):
        if a[k] != b[k]:
            out.append(f"{k}: {b[k]} -> {a[k]}")
    sa, sb = a.get("cpu", {}).get("simd"), b.get("cpu", {}).get("simd")
    if sa != sb:
        out.append(f"CPU SIMD features: {sb if sb is not None else 'not recorded'} -> {sa}")
    return out
