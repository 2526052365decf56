"""Dataset generation throughput: samples/s, bytes/sample, share of time writing.

Examples::

    f2f bench generate --preset combination --n 200 --workers 2
    f2f bench generate --n 4000 --workers 2 --out /work/data/timing.h5     # the issue's target
    f2f bench generate --compare-compression /work/data/blur.h5 --rows 50  # gzip vs lzf vs none

The first form runs ``f2f generate`` into a temporary file (or ``--out``) and reports the
job's figures: samples/s over the whole job (simulation, counterfactuals, writing, merge),
bytes per sample of the final file, and the share of wall time spent writing (shard rows
plus the merge). ``--compare-compression`` rewrites the image chunks of real samples with
each filter and reports ratio and compress/decompress time per image.
"""

from __future__ import annotations

import argparse
import math
import os
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from datagen import layout as L
from datagen.jobs import run_job
from datagen.sample import make_spec
from datagen.writer import COMPRESSIONS, filter_kwargs
from f2f import jsonio

REPEATS = 3


def compare_compression(path: Path, rows: int) -> list[dict[str, float | str]]:
    """Write ``rows`` real images per image column with each filter; time and size it."""
    with h5py.File(path, "r") as f:
        g = f[L.SAMPLES]
        n = min(rows, g[L.FAULTY_RGB].shape[0])
        images = {c: g[c][:n] for c in (L.FAULTY_RGB, L.CLEAN_RGB, L.MASK)}
    raw = sum(a.nbytes for a in images.values())
    count = sum(len(a) for a in images.values())
    out = []
    with tempfile.TemporaryDirectory() as d:
        for comp in COMPRESSIONS:
            p = Path(d) / f"{comp}.h5"
            tw, tr = math.inf, math.inf  # best of REPEATS: the machine is shared
            for _ in range(REPEATS):
                p.unlink(missing_ok=True)
                t0 = time.perf_counter()
                with h5py.File(p, "w") as fo:
                    for c, a in images.items():
                        ds = fo.create_dataset(c, shape=a.shape, dtype=a.dtype,
                                               chunks=(1, *a.shape[1:]), **filter_kwargs(comp))
                        for i in range(len(a)):
                            ds[i] = a[i]
                tw = min(tw, time.perf_counter() - t0)
                t0 = time.perf_counter()
                with h5py.File(p, "r") as fi:
                    for c in images:
                        for i in range(len(images[c])):
                            fi[c][i]
                tr = min(tr, time.perf_counter() - t0)
            size = p.stat().st_size
            out.append({"filter": comp, "ratio": raw / size, "kB_per_image": size / count / 1e3,
                        "write_ms_per_image": 1e3 * tw / count,
                        "read_ms_per_image": 1e3 * tr / count})
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--preset", default="combination")
    parser.add_argument("--n", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--backend", default="local", choices=("local", "ray"))
    parser.add_argument("--compression", default="lzf", choices=COMPRESSIONS)
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    parser.add_argument("--out", type=Path, default=None, help="keep the dataset here")
    parser.add_argument("--compare-compression", type=Path, default=None, metavar="FILE.h5",
                        help="compare filters on the images of an existing dataset")
    parser.add_argument("--rows", type=int, default=50, help="samples for --compare-compression")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures as JSON")


def main(args: argparse.Namespace) -> int:
    if args.compare_compression is not None:
        table = compare_compression(args.compare_compression, args.rows)
        print(f"{'filter':<6} {'ratio':>6} {'kB/img':>8} {'write ms/img':>13} {'read ms/img':>12}")
        for r in table:
            print(f"{r['filter']:<6} {r['ratio']:>6.2f} {r['kB_per_image']:>8.1f} "
                  f"{r['write_ms_per_image']:>13.2f} {r['read_ms_per_image']:>12.2f}")
        if args.json:
            args.json.write_text(jsonio.dumps(table, indent=2))
        return 0
    spec = make_spec(scene="panda", preset=args.preset, n=args.n, seed=args.seed,
                     overrides=tuple(args.overrides), compression=args.compression)
    with tempfile.TemporaryDirectory(dir=args.out.parent if args.out else None) as d:
        out = args.out or Path(d) / "bench.h5"
        t0 = time.perf_counter()
        res = run_job(spec, out, workers=args.workers, backend=args.backend, overwrite=True)
        wall = time.perf_counter() - t0
        with h5py.File(out, "r") as f:
            g = f[L.SAMPLES]
            rerun = float(np.mean(g[L.CLEAN_RERUN][:]))
            t_sample = float(np.mean(g[L.TIME_SAMPLE][:]))
            failure = float(np.mean(g[L.FAILURE][:]))
    figures = {
        "preset": args.preset, "n": args.n, "workers": args.workers, "backend": args.backend,
        "compression": args.compression, "wall_s": wall, "samples_per_s": args.n / wall,
        "bytes_per_sample": res.bytes_per_sample, "write_share": res.write_share,
        "produce_s": res.produce_s, "merge_s": res.merge_s, "worker_write_s": res.write_s,
        "worker_compute_s": res.compute_s, "mean_sample_s": t_sample,
        "counterfactual_rerun_share": rerun, "failure_rate": failure,
    }
    for k, v in figures.items():
        print(f"{k:<28} {v:.4g}" if isinstance(v, float) else f"{k:<28} {v}")
    if args.json:
        args.json.write_text(jsonio.dumps(figures, indent=2))
    return 0
