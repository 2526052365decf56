"""The train/val/test split of a dataset, in one place: the rule ``f2f train`` splits by
(:func:`split_indices`, and :func:`kfold_split` for its folds) and the ``/mask`` index sets
``f2f generate`` writes with it (:func:`write_masks`), so a reader of the file and the
training code can never disagree about which rows are test rows.

The file's sets are the default split of ``f2f train`` (``--split-seed 0``, 20 % test,
10 % of the rest validation, stratified by the ``failure`` column). Layout: the ``/mask``
group of :mod:`datagen.layout`. numpy and h5py only (``learn`` imports this module).

Usage::

    import h5py
    from datagen.splits import read_masks
    with h5py.File("blur.h5") as f:
        split = read_masks(f)        # Split(train=..., val=..., test=...), sorted int64
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import h5py
import numpy as np

from datagen import layout
from f2f.errors import InvalidParameterError

__all__ = [
    "DEFAULT_SEED", "DEFAULT_TEST_FRAC", "DEFAULT_VAL_FRAC", "RULE", "Split", "check_masks",
    "default_split", "kfold_split", "read_masks", "split_indices", "write_masks",
]

DEFAULT_SEED = 0  # f2f train --split-seed
DEFAULT_TEST_FRAC = 0.2  # f2f train --test-frac
DEFAULT_VAL_FRAC = 0.1  # f2f train --val-frac (of the samples that are not test)
RULE = "datagen.splits.split_indices(failure, split_seed, test_frac, val_frac)"


class Split(NamedTuple):
    """Sample indices of the three splits (sorted)."""

    train: np.ndarray
    val: np.ndarray
    test: np.ndarray


def _stratified(
    labels: np.ndarray, seed: int, val_frac: float,
    carve: Callable[[np.ndarray, bool], tuple[np.ndarray, np.ndarray]],
) -> Split:
    """The split rule shared by every split: per class (success, then failure), permute the
    class's indices with ``seed``'s generator, let ``carve`` take the test part and the rest,
    and give ``val_frac`` of the rest (rounded) to validation, the remainder to train."""
    rng = np.random.default_rng(seed)
    labels = np.asarray(labels).astype(bool)
    parts: dict[str, list[np.ndarray]] = {"train": [], "val": [], "test": []}
    for cls in (False, True):
        idx = np.flatnonzero(labels == cls)
        test, rest = carve(idx[rng.permutation(len(idx))], cls)
        n_val = int(round(val_frac * len(rest)))
        parts["test"].append(test)
        parts["val"].append(rest[:n_val])
        parts["train"].append(rest[n_val:])
    return Split(*(np.sort(np.concatenate(parts[k])).astype(np.int64) for k in Split._fields))


def split_indices(
    labels: np.ndarray, seed: int, test_frac: float = DEFAULT_TEST_FRAC,
    val_frac: float = DEFAULT_VAL_FRAC,
) -> Split:
    """Stratified split by sample: ``test_frac`` to test, then ``val_frac`` of the rest to val.

    Deterministic for a given ``seed``; the same seed gives the same split for every model.
    """
    if not (0.0 < test_frac < 1.0 and 0.0 <= val_frac < 1.0):
        raise InvalidParameterError(f"bad split fractions test={test_frac} val={val_frac}")
    def carve(idx: np.ndarray, cls: bool) -> tuple[np.ndarray, np.ndarray]:
        n_test = int(round(test_frac * len(idx)))
        return idx[:n_test], idx[n_test:]

    return _stratified(labels, seed, val_frac, carve)


def kfold_split(
    labels: np.ndarray, fold: int, n_folds: int = 5, seed: int = 0,
    val_frac: float = DEFAULT_VAL_FRAC,
) -> Split:
    """Fold ``fold`` of a stratified ``n_folds``-fold split: that fold is test, ``val_frac``
    of the rest (stratified) is validation, the remainder train.

    Every fold of one (labels, n_folds, seed) partitions the same permutation, so the test
    sets of different folds are disjoint and together cover every sample once: predictions
    of several folds pool into one test set of distinct items. Deterministic.
    """
    if n_folds < 2 or not 0 <= fold < n_folds:
        raise InvalidParameterError(f"fold {fold} of {n_folds}: need n_folds >= 2 and "
                                    f"0 <= fold < n_folds")
    if not 0.0 <= val_frac < 1.0:
        raise InvalidParameterError(f"bad validation fraction {val_frac}")
    def carve(idx: np.ndarray, cls: bool) -> tuple[np.ndarray, np.ndarray]:
        chunks = np.array_split(idx, n_folds)
        rest = np.concatenate([c for k, c in enumerate(chunks) if k != fold])
        rest = rest[np.random.default_rng([seed, fold, int(cls)]).permutation(len(rest))]
        return chunks[fold], rest

    return _stratified(labels, seed, val_frac, carve)


def default_split(labels: np.ndarray) -> Split:
    """The split the file's ``/mask`` holds: ``f2f train``'s default (seed 0, 20 % / 10 %)."""
    return split_indices(labels, DEFAULT_SEED, DEFAULT_TEST_FRAC, DEFAULT_VAL_FRAC)


def write_masks(f: h5py.File) -> Split:
    """Write ``/mask/{train,val,test}`` from the file's ``/samples/failure`` column."""
    labels = np.asarray(f[layout.SAMPLES][layout.FAILURE][()]).astype(bool)
    split = default_split(labels)
    g = f.require_group(layout.MASK_GROUP)
    for name, idx in zip(layout.SPLITS, split):
        if name in g:
            del g[name]
        g.create_dataset(name, data=np.asarray(idx, dtype=np.int64))
    g.attrs[layout.ATTR_SPLIT_RULE] = RULE
    g.attrs[layout.ATTR_SPLIT_SEED] = DEFAULT_SEED
    g.attrs[layout.ATTR_SPLIT_TEST_FRAC] = DEFAULT_TEST_FRAC
    g.attrs[layout.ATTR_SPLIT_VAL_FRAC] = DEFAULT_VAL_FRAC
    g.attrs[layout.ATTR_SPLIT_LABEL] = layout.FAILURE
    return split


def read_masks(f: h5py.File) -> Split | None:
    """The file's ``/mask`` index sets, or None when it has none (files before issue 18)."""
    if layout.MASK_GROUP not in f:
        return None
    g = f[layout.MASK_GROUP]
    return Split(*(np.asarray(g[name][()], dtype=np.int64) for name in layout.SPLITS))


def check_masks(f: h5py.File, labels: np.ndarray | None, n: int) -> list[str]:
    """Problems with the file's ``/mask`` (``f2f validate``): missing sets, indices outside
    0..n-1, overlaps or gaps, unsorted sets, and sets that are not the rule's for ``labels``
    (the ``failure`` column, when it could be read)."""
    if layout.MASK_GROUP not in f:
        return [f"no /{layout.MASK_GROUP} group (the train/val/test index sets f2f generate "
                "writes); regenerate the file with f2f generate"]
    g = f[layout.MASK_GROUP]
    problems: list[str] = []
    sets: dict[str, np.ndarray] = {}
    for name in layout.SPLITS:
        if name not in g or not isinstance(g[name], h5py.Dataset):
            problems.append(f"/{layout.MASK_GROUP}/{name} is missing")
            continue
        a = np.asarray(g[name][()])
        if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
            problems.append(f"/{layout.MASK_GROUP}/{name}: shape {a.shape} dtype {a.dtype}, "
                            "expected a 1-D array of integer sample indices")
            continue
        if len(a) and (a.min() < 0 or a.max() >= n):
            problems.append(f"/{layout.MASK_GROUP}/{name}: indices outside 0..{n - 1}")
        if np.any(np.diff(a) <= 0):
            problems.append(f"/{layout.MASK_GROUP}/{name}: not sorted and unique")
        sets[name] = a
    if problems:
        return problems
    every = np.concatenate(list(sets.values()))
    if len(every) != n or len(np.unique(every)) != n:
        problems.append(f"/{layout.MASK_GROUP}: train, val and test are not a partition of "
                        f"0..{n - 1} ({len(every)} indices, {len(np.unique(every))} distinct)")
        return problems
    if labels is not None and len(labels) == n:
        seed = int(g.attrs.get(layout.ATTR_SPLIT_SEED, DEFAULT_SEED))
        test = float(g.attrs.get(layout.ATTR_SPLIT_TEST_FRAC, DEFAULT_TEST_FRAC))
        val = float(g.attrs.get(layout.ATTR_SPLIT_VAL_FRAC, DEFAULT_VAL_FRAC))
        try:
            want = split_indices(labels, seed, test, val)
        except InvalidParameterError as e:
            return [f"/{layout.MASK_GROUP}: attributes name no valid split ({e})"]
        for name, idx in zip(layout.SPLITS, want):
            if not np.array_equal(sets[name], idx):
                problems.append(f"/{layout.MASK_GROUP}/{name} is not the split {RULE} draws "
                                f"(split_seed {seed}) for the file's failure column")
    return problems
