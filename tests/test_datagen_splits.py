"""The /mask split sets f2f generate writes, the one split rule learn trains by, f2f validate's
check of them, and f2f generate --print-config / --config (issue 18, part 4)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from datagen import layout, splits
from datagen.sample import make_spec
from datagen.validate import check_file


def test_learn_splits_by_the_datagen_rule() -> None:
    import learn.dataset
    import learn.train

    assert learn.dataset.split_indices is splits.split_indices
    assert learn.dataset.kfold_split is splits.kfold_split
    cfg = learn.train.TrainConfig()
    assert (cfg.split_seed, cfg.test_frac, cfg.val_frac) == (
        splits.DEFAULT_SEED, splits.DEFAULT_TEST_FRAC, splits.DEFAULT_VAL_FRAC)


def test_generated_masks_are_the_split_f2f_train_uses(panda40: Path) -> None:
    from learn.dataset import F2FDataset
    from learn.train import TrainConfig, make_split

    with h5py.File(panda40, "r") as f:
        masks = splits.read_masks(f)
        g = f[layout.MASK_GROUP]
        assert g.attrs[layout.ATTR_SPLIT_RULE] == splits.RULE
        assert g.attrs[layout.ATTR_SPLIT_LABEL] == layout.FAILURE
        labels = f[layout.SAMPLES][layout.FAILURE][()]
    assert masks is not None
    assert all(m.dtype == np.int64 for m in masks)
    every = np.sort(np.concatenate(masks))
    assert np.array_equal(every, np.arange(40))  # a partition of the rows
    assert [len(m) for m in masks] == [len(m) for m in splits.default_split(labels)]
    want = make_split(F2FDataset(panda40), TrainConfig())  # what f2f train would use
    for name, idx in zip(layout.SPLITS, masks):
        assert np.array_equal(idx, want[name]), name


def test_validate_checks_the_masks(panda40: Path, tmp_path: Path) -> None:
    assert check_file(panda40) == (40, [])
    swapped = tmp_path / "swapped.h5"
    shutil.copy(panda40, swapped)
    with h5py.File(swapped, "r+") as f:
        g = f[layout.MASK_GROUP]
        train, test = g["train"][()], g["test"][()]
        moved = np.sort(np.concatenate([test[1:], train[:1]]))
        del g["test"]
        g["test"] = moved
        del g["train"]
        g["train"] = np.sort(np.concatenate([train[1:], test[:1]]))
    _, problems = check_file(swapped, quick=True)
    assert any("/mask/train is not the split" in p for p in problems), problems
    overlap = tmp_path / "overlap.h5"
    shutil.copy(panda40, overlap)
    with h5py.File(overlap, "r+") as f:
        g = f[layout.MASK_GROUP]
        val = g["val"][()]
        del g["val"]
        g["val"] = np.sort(np.concatenate([val, g["test"][:1]]))
    _, problems = check_file(overlap, quick=True)
    assert any("not a partition" in p for p in problems), problems
    gone = tmp_path / "gone.h5"
    shutil.copy(panda40, gone)
    with h5py.File(gone, "r+") as f:
        del f[layout.MASK_GROUP]
    _, problems = check_file(gone, quick=True)
    assert any("no /mask group" in p for p in problems), problems


def _f2f(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "bench.cli", *argv], capture_output=True,
                          text=True, timeout=300, check=False)


def _key(doc: dict) -> dict:
    """The job key a config document resolves to (as f2f generate would build it)."""
    from datagen.job_config import check_document, scene_config
    from sim.panda.config import PandaConfig

    doc = check_document(doc, "test")
    j = doc["job"]
    return make_spec(scene="panda", preset=j["preset"], n=j["n"], seed=j["seed"],
                     wmax=j["wmax"], compression=j["compression"],
                     counterfactual=j["counterfactual"], profile=None,
                     base=scene_config(doc, PandaConfig, "test")).key()


def test_print_config_round_trips_through_config(tmp_path: Path, panda40: Path) -> None:
    r = _f2f("generate", "--profile", "naive_rgb", "--preset", "noise", "--n", "7", "--seed",
             "3", "--set", "camera.look_height=0.55", "--print-config")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["job"]["preset"] == "noise" and doc["job"]["n"] == 7
    assert doc["panda"]["perception"]["method"] == "blob_centroid"  # the profile is baked in
    assert doc["panda"]["camera"]["look_height"] == 0.55
    direct = make_spec(scene="panda", preset="noise", n=7, seed=3, profile="naive_rgb",
                       overrides=("camera.look_height=0.55",)).key()
    assert _key(doc) == direct
    (tmp_path / "c.json").write_text(r.stdout)
    # --config FILE, a flag beside it wins, and --print-config shows the result
    r2 = _f2f("generate", "--config", str(tmp_path / "c.json"), "--seed", "9", "--print-config")
    assert r2.returncode == 0, r2.stderr
    doc2 = json.loads(r2.stdout)
    assert doc2["job"]["seed"] == 9 and doc2["panda"] == doc["panda"]
    # TOML holds the same document
    toml = ('[job]\npreset = "noise"\nn = 7\nseed = 3\n[panda.camera]\nlook_height = 0.55\n'
            '[panda.perception]\nmethod = "blob_centroid"\n')
    (tmp_path / "c.toml").write_text(toml)
    r3 = _f2f("generate", "--config", str(tmp_path / "c.toml"), "--print-config")
    assert r3.returncode == 0, r3.stderr
    doc3 = json.loads(r3.stdout)
    assert doc3["panda"]["camera"]["look_height"] == 0.55
    assert doc3["panda"]["perception"]["method"] == "blob_centroid"
    # an existing dataset's stored config gives back that dataset's job key
    r4 = _f2f("generate", "--config", str(panda40), "--print-config")
    assert r4.returncode == 0, r4.stderr
    with h5py.File(panda40, "r") as f:
        stored = json.loads(f.attrs[layout.ATTR_CONFIG])
        key = json.loads(f.attrs[layout.ATTR_JOB_KEY])
    assert json.loads(r4.stdout) == stored
    assert _key(json.loads(r4.stdout)) == key


@pytest.mark.parametrize("text,expect", [
    ('{"job": {"preset": "blur"}, "pandas": {}}', "unknown config key(s) ['pandas']"),
    ('{"job": {"presett": "blur"}}', "unknown config key(s) job.['presett']"),
    ('{"panda": {"camera": {"hieght": 3}}}', "unknown field(s) ['hieght']"),
    ('[1, 2]', "expected a table/object"),
    ('{"job": {"schema_version": 99}}', "schema_version 99"),
])
def test_config_errors_name_the_key(tmp_path: Path, text: str, expect: str) -> None:
    from datagen.job_config import load_config, scene_config
    from f2f.errors import F2FError
    from sim.panda.config import PandaConfig

    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(F2FError, match=None) as e:
        scene_config(load_config(p), PandaConfig, str(p))
    assert expect in str(e.value)
