"""The shard writer's building blocks: HDF5's Fletcher-32 checksum, the superblock's end
of file, the disk-room check (pure functions, no simulation)."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

from datagen.errors import DatasetError
from datagen.writer import check_room, fletcher32_ok, stored_eof


@pytest.mark.parametrize("compression", ["lzf", "gzip", None])
def test_fletcher32_matches_hdf5_and_catches_a_flipped_byte(tmp_path: Path,
                                                            compression: str | None) -> None:
    rng = np.random.default_rng(0)
    path = tmp_path / "c.h5"
    with h5py.File(path, "w") as f:
        # odd and even chunk byte counts; compressible and incompressible content
        for k, shape in enumerate([(1, 37, 53, 3), (1, 64, 64, 3), (1, 1, 1, 1)]):
            ds = f.create_dataset(f"d{k}", shape=(8, *shape[1:]), dtype="u1",
                                  chunks=shape, compression=compression, fletcher32=True)
            for i in range(8):
                ds[i] = (rng.integers(0, 256, shape[1:]) if i % 2 else
                         np.full(shape[1:], i, np.uint8))
    with h5py.File(path, "r") as f:
        for ds in f.values():
            for i in range(8):
                _, chunk = ds.id.read_direct_chunk((i, 0, 0, 0))
                assert fletcher32_ok(chunk)
                for pos in (0, len(chunk) // 2, len(chunk) - 5):
                    if pos < 0:
                        continue
                    broken = bytearray(chunk)
                    broken[pos] ^= 0x5A
                    assert not fletcher32_ok(bytes(broken))


def test_a_flipped_byte_on_disk_fails_both_hdf5_and_the_check(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    with h5py.File(path, "w") as f:
        ds = f.create_dataset("x", data=np.arange(4 * 100, dtype="u1").reshape(4, 100),
                              chunks=(1, 100), compression="lzf", fletcher32=True)
        info = ds.id.get_chunk_info(2)
    with open(path, "r+b") as fh:
        fh.seek(info.byte_offset + 3)
        b = fh.read(1)
        fh.seek(info.byte_offset + 3)
        fh.write(bytes([b[0] ^ 1]))
    with h5py.File(path, "r") as f:
        with pytest.raises(OSError):
            f["x"][2]
        assert fletcher32_ok(f["x"].id.read_direct_chunk((1, 0))[1])
        assert not fletcher32_ok(f["x"].id.read_direct_chunk((2, 0))[1])


@pytest.mark.parametrize("libver", ["earliest", "latest"])
def test_stored_eof_reads_the_superblock(tmp_path: Path, libver: str) -> None:
    path = tmp_path / "e.h5"
    with h5py.File(path, "w", libver=libver) as f:
        f.create_dataset("x", data=np.zeros(10_000))
    assert stored_eof(path) == path.stat().st_size
    (tmp_path / "not.h5").write_bytes(b"plain text, not HDF5")
    assert stored_eof(tmp_path / "not.h5") is None


def test_check_room_refuses_a_merge_the_disk_cannot_hold(tmp_path: Path) -> None:
    check_room(tmp_path / "out.h5", 1)
    with pytest.raises(DatasetError, match=r"needs about .* GB and its disk has .* GB free"):
        check_room(tmp_path / "out.h5", 10**18)
