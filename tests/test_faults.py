"""Tests of the camera fault library (faults/): the paper's faults, statistics, registry."""

from __future__ import annotations

import json
import math
import platform

import cv2
import numpy as np
import pytest
from scipy.special import ndtr, pdtr

import faults
import faults.noise
from f2f.errors import F2FError, InvalidNameError, InvalidParameterError

H, W = 480, 640
X86 = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")


def _scene(seed: int = 0) -> np.ndarray:
    """A rendered-looking 480x640 RGB frame: shaded table, colored cubes, edges, mild noise."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W]
    img = np.zeros((H, W, 3), np.float32)
    img[...] = (170, 150, 120)
    img *= (0.75 + 0.25 * (x / W))[..., None]
    for color, (cx, cy) in zip([(220, 40, 40), (40, 200, 60), (40, 60, 220), (230, 220, 40)],
                               [(120, 140), (400, 120), (250, 330), (520, 360)]):
        cv2.rectangle(img, (cx - 40, cy - 40), (cx + 40, cy + 40), color, -1)
        cv2.circle(img, (cx + 60, cy + 50), 25, [c * 0.6 for c in color], -1)
    img += rng.normal(0, 2.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def scene() -> np.ndarray:
    return _scene()


@pytest.fixture(scope="module")
def texture() -> np.ndarray:
    """Smooth random texture: detail at every position and scale (no grid-aligned edges)."""
    rng = np.random.default_rng(2)
    t = cv2.GaussianBlur(rng.random((H, W, 3)).astype(np.float32), (0, 0), 3.0)
    t = (t - t.mean()) / t.std()
    return np.clip(128 + 45 * t, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def mid_image() -> np.ndarray:
    """Values uniform in [30, 200]: no noise sample below 9 sigma reaches the clip limits."""
    return np.random.default_rng(1).integers(30, 201, (H, W, 3)).astype(np.uint8)


def _tol(p: float, n: int, z: float = 6.0) -> float:
    return z * math.sqrt(max(p * (1 - p), 1e-12) / n)


# --- registry --------------------------------------------------------------------------------

REQUIRED = {
    "blur", "gaussian_noise", "shot_noise", "impulse_noise", "speckle_noise", "defocus_blur",
    "motion_blur", "zoom_blur", "gaussian_blur", "brightness", "over_exposure",
    "under_exposure", "contrast", "jpeg_compression", "pixelate", "dead_pixels",
    "stuck_pixels", "dead_lines", "lens_occlusion", "channel_loss", "channel_swap",
    "vignetting", "frozen_frame", "dropped_frame",
    # ImageNet-C's seven that f2f lacked (issue 18)
    "glass_blur", "snow", "frost", "fog", "elastic_transform", "spatter", "saturate",
}


def test_registry_has_every_fault_of_the_issue() -> None:
    assert REQUIRED <= set(faults.names())
    assert faults.names()[:2] == ["blur", "gaussian_noise"]  # the paper's first


def test_unknown_fault_lists_the_names() -> None:
    with pytest.raises(InvalidNameError) as e:
        faults.apply(np.zeros((4, 4, 3), np.uint8), "blurr")
    assert "blur" in str(e.value) and "dropped_frame" in str(e.value)
    with pytest.raises(InvalidNameError):
        faults.params_for("nope", 1)


# --- the paper's faults ----------------------------------------------------------------------

@pytest.mark.parametrize("k", [1, 2, 5, 50, 60, 70])
def test_blur_equals_cv2_blur_bytewise(scene: np.ndarray, k: int) -> None:
    assert np.array_equal(faults.apply(scene, "blur", k=k), cv2.blur(scene, (k, k)))
    gray = scene[..., 1].copy()
    assert np.array_equal(faults.apply(gray, "blur", k=k), cv2.blur(gray, (k, k)))


@pytest.mark.parametrize("sigma", [1.5, 2.25, 3.0])
def test_uint8_wrap_saturated_fraction_is_analytic(mid_image: np.ndarray, sigma: float) -> None:
    out = faults.apply(mid_image, "gaussian_noise", rng=np.random.default_rng(3), sigma=sigma,
                       mode="uint8_wrap")
    n = out.size
    # Negative samples <= -1 wrap to 256 - n and saturate: P = Phi(-1/sigma).
    p_sat = float(ndtr(-1.0 / sigma))
    assert faults.noise.wrap_saturated_fraction(sigma) == pytest.approx(p_sat)
    assert abs((out == 255).mean() - p_sat) < _tol(p_sat, n)
    # Samples in (-1, 1) truncate to 0: unchanged with P = 2 Phi(1/sigma) - 1.
    p_same = float(2 * ndtr(1.0 / sigma) - 1)
    assert abs((out == mid_image).mean() - p_same) < _tol(p_same, n)
    # The paper's range: roughly 25% (1.5) to 37% (3.0) saturated salt.
    assert 0.24 < p_sat < 0.38


def test_uint8_cast_is_trunc_mod_256_on_x86() -> None:
    """The released code's astype(uint8) of negative floats, as observed on x86."""
    if not X86:
        pytest.skip("float->uint8 cast of negatives is implementation defined off x86")
    x = np.random.default_rng(0).normal(0, 3.0, 200_000)
    with np.errstate(invalid="ignore"):
        cast = x.astype(np.uint8)
    assert np.array_equal(cast, (np.trunc(x) % 256).astype(np.uint8))


def test_uint8_wrap_matches_the_released_code_distribution(mid_image: np.ndarray) -> None:
    if not X86:
        pytest.skip("the released code's cast is implementation defined off x86")
    sigma = 2.0
    rng = np.random.default_rng(11)
    with np.errstate(invalid="ignore"):
        released = cv2.add(mid_image, rng.normal(0, sigma, mid_image.shape).astype(np.uint8))
    ours = faults.apply(mid_image, "gaussian_noise", rng=rng, sigma=sigma, mode="uint8_wrap")
    d_rel = (released.astype(int) - mid_image).ravel()
    d_our = (ours.astype(int) - mid_image).ravel()
    for v in range(0, 8):  # unchanged and small positive offsets
        p = (d_rel == v).mean()
        assert abs((d_our == v).mean() - p) < _tol(p, d_rel.size, 8.0)
    p = (released == 255).mean()
    assert abs((ours == 255).mean() - p) < _tol(p, d_rel.size, 8.0)


@pytest.mark.parametrize("sigma", [3.0, 20.0, 40.0])
def test_clip_mode_has_the_requested_sigma(sigma: float) -> None:
    img = np.full((H, W, 3), 128, np.uint8)
    out = faults.apply(img, "gaussian_noise", rng=np.random.default_rng(4), sigma=sigma)
    d = out.astype(np.float64) - 128
    n = d.size
    # Rounding to integers adds 1/12 to the variance (Sheppard); the std's std. error is
    # sigma / sqrt(2n).
    expect = math.sqrt(sigma**2 + 1.0 / 12.0)
    assert abs(d.std() - expect) < 6 * expect / math.sqrt(2 * n)
    assert abs(d.mean()) < 6 * expect / math.sqrt(n)


def test_clip_mode_clips_at_255() -> None:
    img = np.full((H, W, 3), 250, np.uint8)
    out = faults.apply(img, "gaussian_noise", rng=np.random.default_rng(5), sigma=4.0)
    p = 1 - float(ndtr(4.5 / 4.0))  # round(4 z) >= 5
    assert abs((out == 255).mean() - p) < _tol(p, out.size)
    assert out.min() > 200


# --- the other noises: exact distributions ----------------------------------------------------

def test_shot_noise_pmf_is_poisson() -> None:
    v, photons = 100, 12.0
    img = np.full((H, W, 3), v, np.uint8)
    out = faults.apply(img, "shot_noise", rng=np.random.default_rng(6), photons=photons)
    lam = photons * v / 255.0
    for k in range(0, 12):
        level = min(255, math.floor(k * 255 / photons + 0.5))
        p = float(pdtr(k, lam) - (pdtr(k - 1, lam) if k else 0.0))
        assert abs((out == level).mean() - p) < _tol(p, out.size)


def test_speckle_noise_relative_sigma(mid_image: np.ndarray) -> None:
    img = np.full((H, W, 3), 100, np.uint8)
    out = faults.apply(img, "speckle_noise", rng=np.random.default_rng(7), sigma=0.2)
    d = out.astype(np.float64) - 100
    assert abs(d.std() - 20.0) < 0.1 and abs(d.mean()) < 0.1


def test_impulse_noise_fractions(mid_image: np.ndarray) -> None:
    out = faults.apply(mid_image, "impulse_noise", rng=np.random.default_rng(8), amount=0.2,
                       salt_ratio=0.25)
    assert abs((out == 255).mean() - 0.05) < _tol(0.05, out.size)
    assert abs((out == 0).mean() - 0.15) < _tol(0.15, out.size)
    keep = (out != 0) & (out != 255)
    assert np.array_equal(out[keep], mid_image[keep])


RANDOM = [n for n in faults.names() if faults.spec(n).random]


@pytest.mark.parametrize("name", RANDOM)
def test_same_seed_same_bytes_different_seed_different(scene: np.ndarray, name: str) -> None:
    p = faults.params_for(name, 3)
    a = faults.apply(scene, name, rng=np.random.default_rng(42), **p)
    b = faults.apply(scene, name, rng=np.random.default_rng(42), **p)
    c = faults.apply(scene, name, rng=np.random.default_rng(43), **p)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_random_fault_needs_rng(scene: np.ndarray) -> None:
    with pytest.raises(InvalidParameterError, match="rng"):
        faults.apply(scene, "gaussian_noise", sigma=2.0)
    with pytest.raises(InvalidParameterError, match="Generator"):
        faults.apply(scene, "gaussian_noise", rng=np.random.RandomState(0), sigma=2.0)


# --- every fault, every severity -------------------------------------------------------------

CASES = [(n, s) for n in faults.names() for s in faults.SEVERITIES]


@pytest.mark.parametrize(("name", "severity"), CASES)
def test_every_fault_every_severity(scene: np.ndarray, name: str, severity: int) -> None:
    p = faults.params_for(name, severity)
    assert json.loads(json.dumps(p)) == p  # parameters are stored in datasets
    before = scene.copy()
    out = faults.apply(scene, name, rng=np.random.default_rng(severity), **p)
    assert np.array_equal(scene, before), "the input must not be modified"
    assert out.shape == scene.shape and out.dtype == np.uint8 and out.flags.c_contiguous
    assert not np.shares_memory(out, scene)
    if faults.spec(name).identity_on_single_frame:  # frozen_frame: nothing to repeat
        assert np.array_equal(out, scene)
    else:
        assert not np.array_equal(out, scene), f"{name} severity {severity} did nothing"
    if not faults.spec(name).color_only:
        gray = np.ascontiguousarray(scene[..., 0])
        g = faults.apply(gray, name, rng=np.random.default_rng(severity), **p)
        assert g.shape == gray.shape and g.dtype == np.uint8


def test_gaussian_noise_severity_tables_per_mode() -> None:
    wrap = [faults.params_for("gaussian_noise", s, mode="uint8_wrap")["sigma"] for s in
            faults.SEVERITIES]
    assert wrap[0] == 1.5 and wrap[-1] == 3.0 and wrap == sorted(wrap)
    assert faults.params_for("gaussian_noise", 1)["mode"] == "clip"


MONOTONE = ["blur", "gaussian_noise", "shot_noise", "speckle_noise", "impulse_noise",
            "gaussian_blur", "defocus_blur", "zoom_blur", "brightness", "over_exposure",
            "under_exposure", "contrast", "vignetting", "jpeg_compression", "pixelate",
            "dead_pixels", "stuck_pixels", "dead_lines", "channel_loss", "motion_blur",
            "lens_occlusion", "glass_blur", "fog", "elastic_transform", "spatter"]


@pytest.mark.parametrize("name", MONOTONE)
def test_severity_increases_the_damage(texture: np.ndarray, name: str) -> None:
    err = []
    for s in faults.SEVERITIES:
        p = faults.params_for(name, s)
        out = faults.apply(texture, name, rng=np.random.default_rng(0), **p)
        err.append(float(np.abs(out.astype(np.int16) - texture).mean()))
    assert all(b >= a for a, b in zip(err, err[1:])), err


def test_color_only_faults_reject_gray() -> None:
    gray = np.zeros((8, 8), np.uint8)
    for name in ("channel_loss", "channel_swap"):
        with pytest.raises(InvalidParameterError, match="RGB"):
            faults.apply(gray, name)


# --- semantics of individual faults ----------------------------------------------------------

@pytest.mark.parametrize("sigma", [2.1, 6.4, 12.9])
def test_gaussian_blur_matches_opencv(texture: np.ndarray, sigma: float) -> None:
    ours = faults.apply(texture, "gaussian_blur", sigma=sigma).astype(np.int16)
    ref = cv2.GaussianBlur(texture, (0, 0), sigma).astype(np.int16)
    assert np.abs(ours - ref).max() <= 1


def test_zoom_blur_is_the_mean_of_zoomed_copies(texture: np.ndarray) -> None:
    out = faults.apply(texture, "zoom_blur", max_zoom=1.2, steps=2).astype(np.float64)
    h, w = texture.shape[:2]
    c = ((w - 1) / 2, (h - 1) / 2)
    m = np.array([[1.2, 0, c[0] * -0.2], [0, 1.2, c[1] * -0.2]])
    # The frame itself, then zooms 1.0 and 1.2 (ImageNet-C counts the unzoomed frame twice).
    ref = (2 * texture.astype(np.float64) + cv2.warpAffine(texture, m, (w, h))) / 3
    assert np.abs(out - ref).max() <= 0.5 + 1e-9


def test_motion_blur_kernel_is_a_one_sided_streak() -> None:
    img = np.zeros((101, 101), np.uint8)
    img[50, 50] = 255
    out = faults.apply(img, "motion_blur", rng=np.random.default_rng(0), length=40.0,
                       sigma=None, angle=0.0)
    # out(p) = mean of img(p + d), d = 0..40 along +x: the dot spreads to columns 10..50.
    assert out[50].astype(int).sum() == pytest.approx(255, abs=30)
    assert out[:50].max() == 0 and out[51:].max() == 0
    assert (out[50, 10:51] > 0).all() and out[50, :10].max() == 0 and out[50, 51:].max() == 0
    g = faults.apply(img, "motion_blur", rng=np.random.default_rng(0), length=40.0,
                     sigma=5.0, angle=90.0)  # upward: the dot spreads below it
    col = g[:, 50].astype(int)
    assert col[50] > col[55] > col[60] > col[66] and col[:50].max() == 0 and col[91:].max() == 0

def test_channel_faults(scene: np.ndarray) -> None:
    assert np.array_equal(faults.apply(scene, "channel_swap", order="bgr"), scene[..., ::-1])
    for order in ("rbg", "grb", "gbr", "brg", "rgb"):
        perm = ["rgb".index(c) for c in order]
        assert np.array_equal(faults.apply(scene, "channel_swap", order=order), scene[..., perm])
    out = faults.apply(scene, "channel_loss", channel=1, gain=0.0)
    assert (out[..., 1] == 0).all() and np.array_equal(out[..., [0, 2]], scene[..., [0, 2]])


def test_identities_at_neutral_parameters(scene: np.ndarray) -> None:
    rng = np.random.default_rng(0)
    neutral = {"blur": {"k": 1}, "gaussian_noise": {"sigma": 0.0}, "pixelate": {"factor": 1.0},
               "over_exposure": {"stops": 0.0}, "brightness": {"delta": 0},
               "contrast": {"factor": 1.0}, "zoom_blur": {"steps": 1},
               "dead_pixels": {"fraction": 0.0}, "vignetting": {"strength": 0.0},
               "channel_swap": {"order": "rgb"}, "impulse_noise": {"amount": 0.0}}
    for name, p in neutral.items():
        assert np.array_equal(faults.apply(scene, name, rng=rng, **p), scene), name


def test_dropped_frame_is_black(scene: np.ndarray) -> None:
    assert not faults.apply(scene, "dropped_frame").any()


def test_fixed_defect_map_is_the_same_on_every_frame(scene: np.ndarray) -> None:
    for name in ("dead_pixels", "stuck_pixels", "dead_lines", "lens_occlusion"):
        p = faults.params_for(name, 3, map_seed=9)
        a = faults.apply(scene, name, rng=np.random.default_rng(1), **p)
        b = faults.apply(scene, name, rng=np.random.default_rng(2), **p)
        assert np.array_equal(a, b), name


def test_dead_pixel_fraction(scene: np.ndarray) -> None:
    out = faults.apply(scene, "dead_pixels", rng=np.random.default_rng(0), fraction=0.05)
    dead = (out == 0).all(axis=2) & (scene != 0).any(axis=2)
    assert abs(dead.mean() - 0.05) < _tol(0.05, H * W)


def test_exposure_is_in_linear_light() -> None:
    # sRGB 128 is ~21.6% linear; one stop doubles it to ~43.2% -> sRGB ~ 177.
    img = np.full((2, 2, 3), 128, np.uint8)
    assert abs(int(faults.apply(img, "over_exposure", stops=1.0)[0, 0, 0]) - 177) <= 1
    assert int(faults.apply(img, "under_exposure", stops=1.0)[0, 0, 0]) == pytest.approx(
        92, abs=1)


# --- parameters ------------------------------------------------------------------------------

BAD = [
    ("blur", {"k": 0}), ("blur", {"k": 2.5}), ("blur", {"k": "60"}), ("blur", {"k": True}),
    ("blur", {"kernel": 5}), ("gaussian_noise", {"sigma": -1.0}),
    ("gaussian_noise", {"mode": "wrap"}), ("gaussian_noise", {"sigma": float("nan")}),
    ("jpeg_compression", {"quality": 101}), ("channel_swap", {"order": "rrg"}),
    ("channel_loss", {"channel": 3}), ("motion_blur", {"length": None}),
    ("spatter", {"mode": "oil"}), ("glass_blur", {"max_delta": -1}),
    ("dead_pixels", {"fraction": 1.5}),
]


@pytest.mark.parametrize(("name", "params"), BAD)
def test_invalid_parameters_raise_naming_the_range(scene: np.ndarray, name: str, params: dict
                                                   ) -> None:
    with pytest.raises(InvalidParameterError, match="valid") as e:
        faults.apply(scene, name, rng=np.random.default_rng(0), **params)
    assert isinstance(e.value, F2FError)
    with pytest.raises(InvalidParameterError):
        faults.make_transform(name, **params)


def test_invalid_images_and_severities() -> None:
    with pytest.raises(InvalidParameterError, match="uint8"):
        faults.apply(np.zeros((4, 4, 3), np.float32), "blur")
    with pytest.raises(InvalidParameterError, match="shape"):
        faults.apply(np.zeros((4, 4, 4), np.uint8), "blur")
    for s in (0, 6, True, 2.5, "3", None):
        with pytest.raises(InvalidParameterError, match="severity"):
            faults.params_for("blur", s)  # type: ignore[arg-type]
    assert faults.params_for("blur", 3.0) == faults.params_for("blur", np.int64(3))


def test_error_message_names_the_range() -> None:
    with pytest.raises(InvalidParameterError) as e:
        faults.apply(np.zeros((4, 4, 3), np.uint8), "blur", k=0)
    assert "[1, 255]" in str(e.value)


def test_sample_params_and_transform(scene: np.ndarray) -> None:
    ks = {faults.sample_params("blur", np.random.default_rng(i), k=(50, 70))["k"]
          for i in range(200)}
    assert ks <= set(range(50, 71)) and len(ks) > 15
    a = faults.sample_params("gaussian_noise", np.random.default_rng(1), sigma=(1.5, 3.0),
                             mode="uint8_wrap")
    assert 1.5 <= a["sigma"] <= 3.0 and a["mode"] == "uint8_wrap"
    assert a == faults.sample_params("gaussian_noise", np.random.default_rng(1),
                                     sigma=(1.5, 3.0), mode="uint8_wrap")
    t = faults.make_transform("gaussian_noise", **a)
    assert np.array_equal(t(scene, np.random.default_rng(3)),
                          faults.apply(scene, "gaussian_noise", rng=np.random.default_rng(3), **a))
    assert t.params == a  # type: ignore[attr-defined]


def test_sample_params_defaults_to_the_recommended_distributions() -> None:
    rng = np.random.default_rng(0)
    for name in faults.names():
        for _ in range(20):
            p = faults.sample_params(name, rng)  # validated: inside the valid ranges
            assert json.loads(json.dumps(p)) == p
    wrap = [faults.sample_params("gaussian_noise", rng, mode="uint8_wrap")["sigma"]
            for _ in range(200)]
    assert 1.5 <= min(wrap) and max(wrap) <= 3.0  # the paper's range for the paper's mode
    clip = [faults.sample_params("gaussian_noise", rng)["sigma"] for _ in range(200)]
    assert 20.0 <= min(clip) and max(clip) <= 97.0
    fr = [faults.sample_params("dead_pixels", rng)["fraction"] for _ in range(2000)]
    assert np.median(fr) == pytest.approx(0.01, rel=0.15)  # log-uniform on [0.001, 0.1]
    assert faults.spec("shot_noise").param("photons").dist() == "LogU(3.0, 60.0)"
    assert faults.spec("blur").param("k").dist() == "U{50..70}"
    with pytest.raises(InvalidParameterError):
        faults.sample_params("blur", rng, kernel=(1, 3))


def test_spec_describes_every_parameter() -> None:
    for name in faults.names():
        s = faults.spec(name)
        assert s.summary and len(s.severity) == 5
        for p in s.params:
            assert p.doc, f"{name}.{p.name} lacks its one-line description"
            p.validate(name, p.default) if p.default is not None or p.nullable else None
