"""ImageNet-C compatibility: corrupt()/get_corruption_names(), the seven corruptions f2f
lacked, the fixed mismatches, FaultTransform, and the comparison with the reference package."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import faults
from faults.blur import _chained_copy_sources
from faults.errors import InvalidNameError, InvalidParameterError

SEVEN = ("glass_blur", "snow", "frost", "fog", "elastic_transform", "spatter", "saturate")


def _scene(h: int = 224, w: int = 224, seed: int = 0) -> np.ndarray:
    """Gray table, saturated cubes and disks, mild noise (what the wrist camera sees)."""
    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.float32)
    img[...] = (182, 180, 172)
    for i, color in enumerate([(225, 30, 30), (30, 210, 60), (30, 60, 230), (235, 225, 30)]):
        cx, cy = int(w * (0.2 + 0.2 * i)), int(h * (0.3 + 0.4 * (i % 2)))
        cv2.circle(img, (cx, cy), max(4, w // 12), color, -1)
        cv2.rectangle(img, (cx - w // 25, cy + h // 8), (cx + w // 25, cy + h // 8 + w // 12),
                      color, -1)
    img += rng.normal(0, 2.0, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


@pytest.fixture(scope="module")
def img224() -> np.ndarray:
    return _scene()


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    return _scene(480, 640, 1)


# --- the API -----------------------------------------------------------------------------------

def test_corruption_names_and_subsets() -> None:
    common = faults.get_corruption_names()
    assert len(common) == 15 and common[:3] == ["gaussian_noise", "shot_noise", "impulse_noise"]
    assert faults.get_corruption_names("validation") == ["speckle_noise", "gaussian_blur",
                                                         "spatter", "saturate"]
    assert faults.get_corruption_names("all") == list(faults.CORRUPTIONS)
    assert faults.get_corruption_names("weather") == ["snow", "frost", "fog", "brightness"]
    assert set(faults.CORRUPTIONS) <= set(faults.names())
    assert set(faults.imagenet_names()) == set(faults.CORRUPTIONS)
    assert faults.get_corruption_names("f2f") == faults.names()
    with pytest.raises(InvalidParameterError, match="common"):
        faults.get_corruption_names("everything")


def test_corrupt_by_name_and_number(img224: np.ndarray) -> None:
    for i, name in enumerate(faults.CORRUPTIONS):
        a = faults.corrupt(img224, 2, name, rng=np.random.default_rng(1), scale="imagenet224")
        b = faults.corrupt(img224, 2, corruption_number=i, rng=np.random.default_rng(1),
                           scale="imagenet224")
        assert a.shape == img224.shape and a.dtype == np.uint8 and np.array_equal(a, b), name
        assert not np.array_equal(a, img224), name
    # Keywords as the reference names them, and f2f's own faults at the frame scale.
    out = faults.corrupt(image=img224, severity=3, corruption_name="contrast")
    assert np.array_equal(out, faults.apply(img224, "contrast", factor=0.2))
    assert faults.corrupt(img224, 3, "blur").shape == img224.shape


def test_corrupt_errors_name_the_fix(img224: np.ndarray) -> None:
    with pytest.raises(InvalidNameError, match="glass_blur") as e:
        faults.corrupt(img224, 1, "glass")
    assert "frost" in str(e.value)
    with pytest.raises(InvalidNameError, match="ImageNet-C"):
        faults.corrupt(img224, 1, "blur", scale="imagenet224")  # the paper's, not ImageNet-C's
    with pytest.raises(InvalidParameterError, match="corruption_name"):
        faults.corrupt(img224, 1)
    with pytest.raises(InvalidParameterError, match="0-18"):
        faults.corrupt(img224, 1, corruption_number=19)
    with pytest.raises(InvalidParameterError, match="rng"):
        faults.corrupt(img224, 1, "fog")
    with pytest.raises(InvalidParameterError, match="severity"):
        faults.corrupt(img224, 6, "contrast")
    with pytest.raises(InvalidParameterError, match="scale"):
        faults.corrupt(img224, 1, "contrast", scale="imagenet")  # type: ignore[arg-type]
    with pytest.raises(InvalidParameterError, match="uint8"):
        faults.corrupt(img224.astype(np.float32), 1, "contrast")


def test_corrupt_keeps_the_input_shape(img224: np.ndarray) -> None:
    gray = np.ascontiguousarray(img224[..., 1])
    for name in faults.CORRUPTIONS:
        g = faults.corrupt(gray, 3, name, rng=np.random.default_rng(0), scale="imagenet224")
        assert g.shape == gray.shape and g.dtype == np.uint8, name
    one = faults.corrupt(gray[..., None], 3, "frost", rng=np.random.default_rng(0))
    assert one.shape == gray.shape + (1,)


def test_two_scales_differ_in_pixel_sizes_only() -> None:
    assert faults.params_for("gaussian_blur", 2, scale="imagenet224") == {"sigma": 2.0}
    assert faults.params_for("gaussian_blur", 2)["sigma"] == pytest.approx(2.0 * 480 / 224,
                                                                           abs=0.05)
    for name in ("shot_noise", "contrast", "jpeg_compression", "saturate", "brightness"):
        for s in faults.SEVERITIES:  # no pixel sizes: one table
            assert faults.params_for(name, s) == faults.params_for(name, s, scale="imagenet224")
    assert faults.params_for("motion_blur", 5, scale="imagenet224")["length"] == 40.0
    assert faults.params_for("pixelate", 1, scale="imagenet224") == {"factor": 0.6}


@pytest.mark.parametrize("name", SEVEN)
def test_seven_new_corruptions_are_seeded_and_pure(frame: np.ndarray, name: str) -> None:
    for s in faults.SEVERITIES:
        p = faults.params_for(name, s)
        a = faults.apply(frame, name, rng=np.random.default_rng(5), **p)
        b = faults.apply(frame, name, rng=np.random.default_rng(5), **p)
        assert np.array_equal(a, b) and a.shape == frame.shape and not np.array_equal(a, frame)
    if faults.spec(name).random:
        c = faults.apply(frame, name, rng=np.random.default_rng(6), **p)
        assert not np.array_equal(a, c)


# --- semantics of the new and the fixed corruptions --------------------------------------------

@pytest.mark.parametrize(("h", "w", "d"), [(30, 40, 1), (25, 31, 2), (50, 37, 4)])
def test_glass_blur_shuffle_is_imagenet_c_sequential_copy(h: int, w: int, d: int) -> None:
    """The vectorized chains equal the per-pixel loop (rows h-d..d+1, columns w-d..d+1, each
    pixel taking its neighbour's *current* value, offsets U{-d..d-1})."""
    got = _chained_copy_sources(h, w, d, np.random.default_rng(3))
    rng = np.random.default_rng(3)
    rows, cols = np.arange(d + 1, h - d + 1), np.arange(d + 1, w - d + 1)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    off = rng.integers(-d, d, size=(2, *rr.shape))
    x = np.arange(h * w).reshape(h, w)
    for i in range(len(rows) - 1, -1, -1):
        for j in range(len(cols) - 1, -1, -1):
            r, c = rr[i, j], cc[i, j]
            x[r, c] = x[r + off[0, i, j], c + off[1, i, j]]
    assert np.array_equal(got, x.ravel())


def test_brightness_keeps_hue_and_saturation() -> None:
    img = np.array([[[200, 30, 30], [30, 200, 60], [120, 120, 120], [0, 0, 0]]], np.uint8)
    out = faults.apply(img, "brightness", delta=51.0).astype(int)
    red = out[0, 0]
    assert red[0] == 251 and red[1] == red[2] == round(30 * 251 / 200)  # still pure red
    hsv_in = cv2.cvtColor(img, cv2.COLOR_RGB2HSV_FULL).astype(int)
    hsv_out = cv2.cvtColor(out.astype(np.uint8), cv2.COLOR_RGB2HSV_FULL).astype(int)
    assert np.abs(hsv_in[0, :2, 0] - hsv_out[0, :2, 0]).max() <= 1  # hue
    assert np.abs(hsv_in[0, :2, 1] - hsv_out[0, :2, 1]).max() <= 2  # saturation
    assert list(out[0, 2]) == [171, 171, 171] and list(out[0, 3]) == [51, 51, 51]


def test_contrast_pulls_each_channel_to_its_own_mean(frame: np.ndarray) -> None:
    out = faults.apply(frame, "contrast", factor=0.0)
    means = frame.reshape(-1, 3).mean(axis=0)
    assert np.abs(out.reshape(-1, 3) - np.round(means)).max() <= 0.5


def test_saturate_scales_saturation_keeping_value(img224: np.ndarray) -> None:
    out = faults.apply(img224, "saturate", gain=0.0, offset=0.0)  # fully gray, same value
    assert np.array_equal(out.max(axis=2), img224.max(axis=2))
    assert (out.max(axis=2) - out.min(axis=2)).max() == 0
    tint = faults.apply(np.full((2, 2, 3), 100, np.uint8), "saturate", gain=1.0, offset=0.2)
    assert list(tint[0, 0]) == [100, 80, 80]  # gray has hue 0 (red), as in ImageNet-C


def test_pixelate_is_a_box_average_at_any_factor() -> None:
    from PIL import Image

    img = np.random.default_rng(0).integers(0, 256, (224, 224, 3)).astype(np.uint8)
    for f in (0.6, 0.5, 0.4, 0.3, 0.25):
        ours = faults.apply(img, "pixelate", factor=f)
        n = int(224 * f)
        pil = Image.fromarray(img).resize((n, n), Image.Resampling.BOX)
        ref = np.asarray(pil.resize((224, 224), Image.Resampling.NEAREST))
        assert np.abs(ours.astype(int) - ref).max() <= 1, f


def test_frost_reads_no_file_and_matches_the_photographs_statistics(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    def no_open(*a: object, **k: object) -> None:
        raise AssertionError("frost must not read a file")

    monkeypatch.setattr(builtins, "open", no_open)
    monkeypatch.setattr(cv2, "imread", no_open)
    from faults._textures import FROST_PANES, frost_texture

    means = []
    for s in range(30):
        t = frost_texture(np.random.default_rng(s), 120, 160, 24.0)
        means.append(t.reshape(-1, 3).mean(axis=0))
    ref = np.array(FROST_PANES)[:, :3].mean(axis=0)
    assert np.abs(np.mean(means, axis=0) - ref).max() < 25.0


def test_elastic_transform_rms_displacement() -> None:
    """A horizontal ramp shows the x displacement directly: out - in = dx (bilinear)."""
    ramp = np.tile(np.arange(40, 200, dtype=np.float64) * 1.0, (160, 1))
    img = np.clip(ramp, 0, 255).astype(np.uint8)
    out = faults.apply(img, "elastic_transform", rng=np.random.default_rng(0), amplitude=3.0,
                       sigma=4.0).astype(np.float64)
    dx = (out - img)[20:-20, 20:-20]
    assert 2.4 < dx.std() < 3.6


# --- FaultTransform ------------------------------------------------------------------------------

def test_fault_transform_types_and_seeding(img224: np.ndarray) -> None:
    torch = pytest.importorskip("torch")
    from PIL import Image

    t = faults.FaultTransform("gaussian_noise", severity=2, seed=7)
    a = t(img224)
    assert np.array_equal(a, t(img224.copy()))  # keyed by content: same image, same bytes
    assert np.array_equal(t(img224, key=3), t(img224, key=3))
    assert not np.array_equal(t(img224, key=3), t(img224, key=4))
    assert np.array_equal(a, faults.apply(img224, "gaussian_noise", rng=t.rng(img224),
                                          **faults.params_for("gaussian_noise", 2)))
    chw = torch.from_numpy(img224).permute(2, 0, 1)
    y = t(chw, key=3)
    assert y.dtype == torch.uint8 and y.shape == chw.shape
    assert np.array_equal(y.permute(1, 2, 0).numpy(), t(img224, key=3))
    f = t(chw.float() / 255, key=3)
    assert f.dtype == torch.float32 and torch.allclose(f * 255, y.float())
    batch = t(torch.stack([chw, chw]), key=3)
    assert batch.shape == (2, 3, 224, 224) and not torch.equal(batch[0], batch[1])
    pil = t(Image.fromarray(img224), key=3)
    assert isinstance(pil, Image.Image) and np.array_equal(np.asarray(pil), t(img224, key=3))
    assert t(img224[..., 0]).shape == (224, 224)
    with pytest.raises(InvalidParameterError, match="tensor"):
        t(chw[:2])
    with pytest.raises(InvalidParameterError, match="numpy"):
        t([1, 2, 3])
    with pytest.raises(InvalidNameError, match="fog"):
        faults.FaultTransform("fogg")


class _Images:
    def __init__(self, images: np.ndarray, transform: faults.FaultTransform) -> None:
        self.images, self.transform = images, transform

    def __len__(self) -> int:
        return len(self.images)

    def __getitem__(self, i: int) -> np.ndarray:
        return self.transform(self.images[i], key=i)


def test_fault_transform_in_a_dataloader_with_workers(img224: np.ndarray) -> None:
    torch = pytest.importorskip("torch")
    from torch.utils.data import DataLoader

    imgs = np.stack([np.roll(img224, 7 * i, axis=1) for i in range(6)])
    ds = _Images(imgs, faults.FaultTransform("snow", severity=2, seed=1))
    inline = [ds[i] for i in range(len(ds))]
    dl = DataLoader(ds, batch_size=2, num_workers=2, shuffle=False)
    got = torch.cat([b for b in dl]).numpy()
    assert np.array_equal(got, np.stack(inline))


# --- the reference package ---------------------------------------------------------------------

@pytest.fixture(scope="module")
def reference():  # type: ignore[no-untyped-def]
    from bench.bench_imagenet_c import load_reference

    ref = load_reference()
    if ref is None:
        pytest.skip("imagecorruptions is not installed (make setup installs it --no-deps)")
    return ref


@pytest.fixture(scope="module")
def images224() -> list[np.ndarray]:
    """A real wrist frame of the Panda scene and a textured synthetic scene, at 224."""
    from bench.bench_imagenet_c import panda_images

    rng = np.random.default_rng(2)
    tex = cv2.GaussianBlur(rng.random((224, 224, 3)).astype(np.float32), (0, 0), 2.0)
    tex = np.clip(128 + 45 * (tex - tex.mean()) / tex.std(), 0, 255).astype(np.uint8)
    return panda_images(1) + [np.ascontiguousarray(np.maximum(tex, _scene(seed=3) // 2))]


# Draws per image: enough to put a mean's standard error well under the tolerance where a
# corruption's PSNR varies a lot per draw; the reference's glass blur costs ~1.5 s per call.
REPS = {"glass_blur": 1, "frost": 12, "spatter": 12, "fog": 8}


@pytest.mark.slow
@pytest.mark.parametrize("name", faults.CORRUPTIONS)
def test_psnr_within_tolerance_of_imagecorruptions(reference, images224: list[np.ndarray],  # type: ignore[no-untyped-def]
                                                   name: str) -> None:
    from bench.bench_imagenet_c import compare

    reps = REPS.get(name, 3)
    images = images224[:1] if name == "glass_blur" else images224
    rows = compare(reference, images, [name], lambda _n: reps)
    for r in rows:
        assert math.isfinite(r.f2f_db) and math.isfinite(r.ref_db)
        assert r.ok, (f"{name} severity {r.severity}: f2f {r.f2f_db:.2f} dB vs reference "
                      f"{r.ref_db:.2f} dB (diff {r.diff_db:+.2f}, tolerance "
                      f"{r.tolerance_db:.2f})")


def test_pixel_sizes_scale_with_the_frame_width() -> None:
    """Param(pixels=True) marks what scales for a 320-wide camera (forest streams)."""
    half = faults.scale_pixel_params("motion_blur", faults.params_for("motion_blur", 3), 0.5)
    assert half["length"] == pytest.approx(64.3 / 2) and half["sigma"] == pytest.approx(17.1 / 2)
    assert faults.scale_pixel_params("snow", faults.params_for("snow", 3), 0.5)[
        "flake_px"] == pytest.approx(8.6 / 2)
    assert faults.scale_pixel_params("pixelate", {"factor": 0.2}, 0.5) == {"factor": 0.2}
    noise = faults.params_for("gaussian_noise", 3)
    assert faults.scale_pixel_params("gaussian_noise", noise, 0.5) == noise  # intensity units
    assert faults.scale_pixel_params("blur", {"k": 60}, 0.5) == {"k": 30}
