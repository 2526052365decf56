"""A small synthetic dataset in the docs/dataset.md layout, for tests and smoke runs.

No rendering: each sample is a grey table with one colored square "cube" seen from a
top-down camera. A fault of random severity is applied to the image (box blur or additive
noise), and the label is learnable from the inputs: the execution "fails" when the
severity is above a threshold (seen in the image) or the planned pick point is far from
the cube (seen in the pick dot image against the cube). This is a fixture to exercise the
reader and the models, not data to report results on.

    write_synthetic_dataset("tiny.h5", n=64, seed=0)
"""

from __future__ import annotations

import os

import cv2
import h5py
import numpy as np

from datagen.layout import IK_NAMES
from learn import constants as C

OUTCOME_NAMES = ("success", "missed_grasp")

# Camera 0.8 m above the table looking straight down (OpenCV axes in the world):
# x_cam = +x_world, y_cam = -y_world, z_cam = -z_world.
CAM_HEIGHT = 0.8  # [m]
FOCAL = 500.0  # [px]


def camera() -> tuple[np.ndarray, np.ndarray]:
    """(K (3,3), world_T_camera (4,4)) of the synthetic top-down camera."""
    k = np.array([[FOCAL, 0, C.RAW_WIDTH / 2], [0, FOCAL, C.RAW_HEIGHT / 2], [0, 0, 1.0]])
    t = np.eye(4)
    t[:3, :3] = np.diag([1.0, -1.0, -1.0])
    t[2, 3] = CAM_HEIGHT
    return k, t


def fake_fk(q: np.ndarray) -> np.ndarray:
    """The fixture's "forward kinematics": the first three joints are the TCP xyz [m]."""
    return np.asarray(q, dtype=np.float64)[:3].copy()


def write_synthetic_dataset(  # noqa: PLR0915
    path: str | os.PathLike[str],
    n: int = 64,
    seed: int = 0,
    height: int = C.RAW_HEIGHT,
    width: int = C.RAW_WIDTH,
    wmax: int = 12,
) -> None:
    """Write ``n`` synthetic samples (height x width images) to ``path``."""
    rng = np.random.default_rng(seed)
    k, pose = camera()
    s = height / C.RAW_HEIGHT
    k_img = k.copy()
    k_img[:2] *= s
    faulty = np.zeros((n, height, width, 3), np.uint8)
    clean = np.zeros_like(faulty)
    mask = np.zeros_like(faulty)
    wp = np.zeros((n, wmax, 7), np.float32)
    wl = np.zeros(n, np.int32)
    ik = np.full((n, 5, 7), np.nan, np.float32)
    pick_xyz = np.zeros((n, 3), np.float32)
    place_xyz = np.zeros((n, 3), np.float32)
    fault_type = []
    failure = np.zeros(n, bool)
    for i in range(n):
        img = np.full((height, width, 3), 120, np.uint8)
        # Cube position on the table: x, y = U(-0.2, 0.2) m.
        cx, cy = rng.uniform(-0.2, 0.2, 2)
        u = FOCAL * cx / CAM_HEIGHT * s + width / 2
        v = -FOCAL * cy / CAM_HEIGHT * s + height / 2
        half = int(25 * s)
        img[int(v) - half:int(v) + half, int(u) - half:int(u) + half] = (200, 30, 30)
        clean[i] = img
        # Fault: none with p=0.2, else blur or noise with severity = U(0, 1).
        kind = rng.choice(["none", "blur", "noise"], p=[0.2, 0.4, 0.4])
        sev = 0.0 if kind == "none" else float(rng.uniform(0, 1))
        if kind == "blur":
            ks = max(1, int(round(sev * 60 * s)))
            out = cv2.blur(img, (ks, ks))
        elif kind == "noise":
            noise = rng.normal(0, 120 * sev, img.shape)
            out = np.clip(img + noise, 0, 255).astype(np.uint8)
        else:
            out = img.copy()
        faulty[i] = out
        m = (np.abs(out.astype(int) - (200, 30, 30)).sum(-1) < 90)[..., None]
        mask[i] = out * m
        # Planned pick point: the cube, off by an error that grows with severity.
        err = rng.normal(0, 0.05 * sev, 2)
        pick = np.array([cx + err[0], cy + err[1], 0.02])
        place = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.2, 0.2), 0.02])
        pick_xyz[i], place_xyz[i] = pick, place
        ik[i] = 0.0
        ik[i, 1, :3], ik[i, 4, :3] = pick, place  # fake_fk reads joints 0..2 as xyz
        ik[i, 1, 3:] = rng.normal(0, 1, 4)
        ik[i, 4, 3:] = rng.normal(0, 1, 4)
        nw = int(rng.integers(2, wmax + 1))
        wl[i] = nw
        wp[i, :nw] = np.linspace(ik[i, 1], ik[i, 4], nw)
        fault_type.append(str(kind))
        failure[i] = sev > 0.6 or float(np.hypot(*err)) > 0.04
    with h5py.File(path, "w") as f:
        g = f.create_group(C.SAMPLES_GROUP)
        for name, arr in ((C.COL_FAULTY_RGB, faulty), (C.COL_CLEAN_RGB, clean),
                          (C.COL_MASK, mask)):
            g.create_dataset(name, data=arr, chunks=(1, height, width, 3), compression="lzf")
        g.create_dataset(C.COL_WAYPOINTS, data=wp)
        g.create_dataset(C.COL_WAYPOINTS_LEN, data=wl)
        d = g.create_dataset(C.COL_IK_TARGETS, data=ik)
        d.attrs[C.ATTR_NAMES] = list(IK_NAMES)
        g.create_dataset(C.COL_CAMERA_K, data=np.repeat(k_img[None], n, 0).astype(np.float32))
        g.create_dataset(C.COL_CAMERA_POSE, data=np.repeat(pose[None], n, 0).astype(np.float32))
        g.create_dataset(C.COL_PICK_XYZ, data=pick_xyz)
        g.create_dataset(C.COL_PLACE_XYZ, data=place_xyz)
        g.create_dataset(C.COL_FAULT_TYPE, data=np.array(fault_type, dtype=object),
                         dtype=h5py.string_dtype())
        o = g.create_dataset("outcome", data=failure.astype(np.int8))
        o.attrs[C.ATTR_NAMES] = list(OUTCOME_NAMES)
        g.create_dataset(C.COL_FAILURE, data=failure)
