"""Forest quadrotor throughput: simulated km per wall hour with the camera at 16 fps.

Examples::

    f2f bench forest                    # 30 s of flight, good light, no shadows
    f2f bench forest --seconds 60 --condition dark_shadows
    f2f bench forest --failure-table --seconds 8 --seeds 0 1   # failure rate per condition

Flies the planner (default depth: semidense; ``--depth true`` or ``--set
planner.depth_source=true``) with no
recovery maneuvers (policy none) and reports: simulated distance per wall-clock hour and
per CPU hour for one process, the per-stage split (every frame rendered in RGB
and true depth, post-processed, depth from motion, failure label, 78-primitive planning,
physics at 400 Hz), render ms per frame (RGB + depth), perception ms per frame (depth from
motion), and the rest. ``--failure-table`` instead measures the per-frame failure rate of
every condition (planner on true depth, so the route is the same whatever perception does)
and prints the Markdown table of docs/forest.md.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np

from f2f import jsonio
from f2f.errors import InvalidParameterError
from f2f.paths import output_file
from sim.forest.constants import DEPTH_SOURCES


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--seconds", type=float, default=30.0, help="simulated seconds per run")
    parser.add_argument("--condition", default="good")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--failure-table", action="store_true")
    parser.add_argument("--label-table", action="store_true",
                        help="per condition: depth-quality vs trajectory label rates, band "
                        "coverage and error, flying on --depth")
    parser.add_argument("--paired-label-table", action="store_true",
                        help="the trajectory label of every condition on one shared route "
                        "(planner on rendered depth, each condition's --depth perception "
                        "in shadow): rates, rates with a trunk in reach, paired CIs")
    parser.add_argument("--depth-table", action="store_true",
                        help="every depth variant on the same frames: band coverage, error")
    parser.add_argument("--picture", default="", help="--depth-table: PNG of one frame")
    parser.add_argument("--depth", default=None,
                        choices=DEPTH_SOURCES,
                        help="the planner's depth (default semidense) for the throughput run "
                        "(= --set planner.depth_source=..., a --set wins), --label-table and "
                        "--paired-label-table; the others fly on their own depth")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1],
                        help="the tables' forests (the throughput run flies --seed)")
    parser.add_argument(
        "--conditions",
        nargs="+",
        default=None,
        help="conditions of the tables (default: every named condition; --failure-table "
        "adds every fault family, --paired-label-table fault:motion_blur)",
    )
    parser.add_argument("--compare", nargs="*", default=None, metavar="DEPTH",
                        help="throughput of each depth source (default: true stereo "
                        "semidense) with every label on and off, in one run, with ratios")
    parser.add_argument("--no-labels", action="store_true",
                        help="--compare: only the label-free flights (what distance runs fly)")
    parser.add_argument("--skip", type=int, default=16, help="frames skipped at the start")
    parser.add_argument("--json", default="", help="also write the figures to this JSON file")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="config override of every flight, applied last (a --set wins), "
                        "e.g. planner.depth_source=true (repeatable)")


def check_runs(conditions: list[str], seeds: list[int], seconds: float, skip: int,
               sets: list[str] | None = None) -> None:
    """Refuse, before any flight, what would fail (or fly nothing) part way through a
    table: repeated or unknown conditions (a fault family included), negative or repeated
    seeds, no frame to measure, a negative ``skip``, a bad ``--set``."""
    from datagen.forest import fault_stream
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    if not conditions or len(set(conditions)) != len(conditions):
        raise InvalidParameterError(
            f"--conditions must name distinct conditions, got {conditions}")
    if not seeds or len(set(seeds)) != len(seeds) or min(seeds) < 0:
        raise InvalidParameterError(
            f"--seeds must be distinct non-negative integers, got {seeds}")
    if not seconds > 0 or skip < 0:
        raise InvalidParameterError(
            f"--seconds must be > 0 and --skip >= 0, got {seconds} and {skip}")
    base = apply_overrides(SimConfig(), list(sets or []))
    if int(seconds * base.camera.fps) < 1:
        raise InvalidParameterError(
            f"--seconds {seconds} is less than one frame at {base.camera.fps:g} fps; use "
            f">= {1 / base.camera.fps:g}")
    for name in conditions:
        fault_stream(condition(name, base), 0)  # an unknown name or family: listed


def throughput(condition_name: str, seed: int, seconds: float,
               sets: list[str] | None = None) -> dict[str, float]:
    """One process flying ``seconds`` of forest: km per wall hour and per CPU hour (the
    process's own CPU time: on a shared machine the wall clock measures the neighbours
    too) and the per-stage split [ms per frame]."""
    from datagen.forest import make_flight
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    cfg = apply_overrides(condition(condition_name, SimConfig()), sets or [])
    fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 5.0)
    n = int(seconds * cfg.camera.fps)
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        fl.step(None, record=False)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    st = fl.stats
    fl.close()
    st.per_frame()
    return dict(
        condition=condition_name,  # type: ignore[dict-item]
        depth_source=cfg.planner.depth_source,  # type: ignore[dict-item]
        frames=n,
        sim_s=n * fl.frame_dt,
        wall_s=wall,
        cpu_s=cpu,
        km_per_wall_hour=st.distance_flown / 1000.0 / (wall / 3600.0),
        km_per_cpu_hour=st.distance_flown / 1000.0 / (cpu / 3600.0),
        realtime_factor=n * fl.frame_dt / wall,
        frame_ms=wall / n * 1e3,
        render_ms=st.render_ms,
        perception_ms=st.perception_ms,
        # illumination, map fusion, both labels
        map_and_labels_ms=st.observe_ms - st.render_ms - st.perception_ms,
        plan_ms=st.plan_ms,
        physics_ms=st.physics_ms,
        # the same split in the process's CPU time [ms per frame] (llvmpipe's render
        # threads included): what compares on a shared machine
        cpu_frame_ms=cpu / n * 1e3,
        render_cpu_ms=st.render_cpu_ms,
        perception_cpu_ms=st.perception_cpu_ms,
        map_and_labels_cpu_ms=st.observe_cpu_ms - st.render_cpu_ms - st.perception_cpu_ms,
        plan_cpu_ms=st.plan_cpu_ms,
        physics_cpu_ms=st.physics_cpu_ms,
        frames_per_cpu_s=n / cpu,
        mean_speed=st.distance_flown / (n * fl.frame_dt),  # [m/s] (the cone cap slows semidense)
        interventions=st.interventions,
    )


def compare(depths: list[str], condition_name: str, seed: int, seconds: float,
            sets: list[str], label_modes: tuple[bool, ...] = (True, False),
            ) -> list[dict[str, float]]:
    """:func:`throughput` of each depth source with every label on (what the label tables
    fly) and off (what the distance runs fly: only the planner's renders), one after the
    other in this process, with the load average before and after each; ``label_modes``:
    which of the two to fly (labels on: True)."""
    import itertools
    import os

    from tqdm import tqdm

    from bench.commands.fly import NO_LABELS

    rows = []
    runs = list(itertools.product(depths, label_modes))
    for d, labels in tqdm(runs, desc="depth x labels", leave=False):
        la = os.getloadavg()[0]
        r = throughput(condition_name, seed, seconds,
                       [f"planner.depth_source={d}", *sets, *([] if labels else NO_LABELS)])
        r.update(labels=labels, load_before=la,  # type: ignore[dict-item]
                 load_after=os.getloadavg()[0])
        rows.append(r)
    return rows


def compare_table(rows: list[dict[str, Any]]) -> list[str]:
    """The Markdown table of :func:`compare`'s rows: km per CPU and wall hour, frames per
    CPU second and mean speed (so a slow flight and a slow frame are told apart), CPU ms per
    frame in all and per stage (render, perception = the depth source, map fusion and
    labels, plan, physics; the rest is the loop), the labels-off speed-up, the load."""
    out = ["| depth | labels | km / CPU h | km / wall h | frames / CPU s | m/s | CPU ms / frame "
           "| render | perception | map + labels | plan | physics | x CPU (labels off / on) "
           "| load |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for j, row in enumerate(rows):
        on = row if row["labels"] else rows[j - 1] if j else None  # its labelled flight
        ratio = (f"{row['km_per_cpu_hour'] / on['km_per_cpu_hour']:.2f}"
                 if on is not None and on["labels"] and on["depth_source"] == row["depth_source"]
                 else "n/a")
        out.append(
            f"| {row['depth_source']} | {'on' if row['labels'] else 'off'} | "
            f"{row['km_per_cpu_hour']:.1f} | {row['km_per_wall_hour']:.1f} | "
            f"{row['frames_per_cpu_s']:.1f} | {row['mean_speed']:.2f} | "
            f"{row['cpu_frame_ms']:.1f} | {row['render_cpu_ms']:.1f} | "
            f"{row['perception_cpu_ms']:.1f} | {row['map_and_labels_cpu_ms']:.1f} | "
            f"{row['plan_cpu_ms']:.1f} | {row['physics_cpu_ms']:.1f} | {ratio} | "
            f"{row['load_before']:.1f}-{row['load_after']:.1f} |")
    return out


def failure_rates(
    conditions: list[str], seeds: list[int], seconds: float, skip: int,
    sets: list[str] | None = None,
) -> dict[str, dict[str, float | None]]:
    """Per-frame failure rate of each condition (planner on true depth; ``sets``: config
    overrides applied after it, a --set wins). With ``failure.depth_label`` off the rate,
    error and coverage are None (not measured), not 0."""
    from tqdm import tqdm

    from datagen.forest import make_flight
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    out: dict[str, dict[str, float | None]] = {}
    for name in tqdm(conditions, desc="conditions", leave=False):
        flags, errs, covs = [], [], []
        labelled = True
        for seed in seeds:
            cfg = apply_overrides(condition(name, SimConfig()),
                                  ["planner.depth_source=true", *(sets or [])])
            labelled = cfg.failure.depth_label
            fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 5.0)
            for k in range(skip + int(seconds * cfg.camera.fps)):
                obs = fl.step(None, record=False)
                if k >= skip:
                    flags.append(fl.monitor.since_fail <= cfg.failure.hold_frames)
                    errs.append(obs.label.rel_error)
                    covs.append(obs.label.coverage)
            fl.close()
        out[name] = dict(
            failure_rate=float(np.mean(flags)),
            median_rel_error=float(np.nanmedian(errs)) if np.isfinite(errs).any() else float("nan"),
            mean_coverage=float(np.mean(covs)),
            frames=len(flags),
        ) if labelled else dict(failure_rate=None, median_rel_error=None, mean_coverage=None,
                                frames=len(flags))
    return out


def label_rates(
    conditions: list[str], seeds: list[int], seconds: float, skip: int, depth: str,
    sets: list[str] | None = None,
) -> dict[str, dict[str, float | None]]:
    """Per condition, flying on ``depth`` (no maneuvers): how often the depth-quality label
    and the paper's trajectory label fire, how often both do, and the planner's depth in its
    band (coverage, median relative error) against rendered depth. A figure whose label is
    off (``failure.depth_label``, ``trajectory_label``, ``band_quality``) is None (not
    measured), not 0; with the trajectory label off every frame after ``skip`` counts."""
    from tqdm import tqdm

    from datagen.forest import make_flight
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition

    if depth == "true":  # the navigator judges no trajectory: nothing to count
        raise InvalidParameterError(
            "--label-table compares the planner's depth with rendered depth: with --depth "
            "true there is no trajectory label; use semidense, stereo or sparse")

    out: dict[str, dict[str, float | None]] = {}
    for name in tqdm(conditions, desc="conditions", leave=False):
        dq, tr, cov, err = [], [], [], []
        for seed in seeds:
            cfg = apply_overrides(condition(name, SimConfig()),
                                  [f"planner.depth_source={depth}", *(sets or [])])
            on = cfg.failure
            fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 5.0)
            for k in range(skip + int(seconds * cfg.camera.fps)):
                obs = fl.step(None, record=False)
                if k >= skip and (fl.last_traj is not None or not on.trajectory_label):
                    dq.append(bool(obs.label.failed))
                    tr.append(fl.last_traj is not None and bool(fl.last_traj.failed))
                    if obs.quality is not None:
                        cov.append(obs.quality.coverage)
                        err.append(obs.quality.rel_error)
            fl.close()
        a, b = np.array(dq, bool), np.array(tr, bool)
        r: dict[str, float | None] = dict(
            depth_label_rate=float(a.mean()),
            trajectory_label_rate=float(b.mean()),
            both_rate=float((a & b).mean()),
            p_traj_given_depth_ok=float(b[~a].mean()) if (~a).any() else float("nan"),
            band_coverage=float(np.nanmean(cov)) if cov else float("nan"),
            band_rel_error=float(np.nanmedian(err)) if np.isfinite(err).any() else float("nan"),
            frames=len(a),
        )
        off = [*(["depth_label_rate"] if not on.depth_label else []),
               *(["trajectory_label_rate"] if not on.trajectory_label else []),
               *(["band_coverage", "band_rel_error"] if not on.band_quality else [])]
        if not (on.depth_label and on.trajectory_label):
            off += ["both_rate", "p_traj_given_depth_ok"]  # these need both labels
        r.update(dict.fromkeys(off))
        out[name] = r
    return out


def depth_variants(
    conditions: list[str], seeds: list[int], seconds: float, skip: int,
    picture: str = "", picture_frame: int = 40, sets: list[str] | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """Every depth variant on the same frames: the planner flies on rendered depth (so the
    route is the same), and each frame the semi-dense filter, stereo SGBM (the right camera
    rendered too) and the sparse estimator all estimate depth; coverage and median relative
    error in the planner's band against rendered depth, per condition and variant (mean
    coverage, median of the per-frame median errors). ``picture``: a PNG of the first
    condition's frame ``picture_frame`` of the first seed, one panel per variant."""
    import cv2
    from tqdm import tqdm

    from datagen.forest import make_flight
    from sim.config import apply_overrides
    from sim.forest.config import SimConfig, condition
    from sim.forest.depth_quality import quality, sparse_to_map
    from sim.forest.perception import DepthFromMotion
    from sim.forest.semidense import SemiDenseDepth
    from sim.forest.stereo import StereoDepth

    out: dict[str, dict[str, dict[str, float]]] = {}
    for ci, name in enumerate(tqdm(conditions, desc="conditions", leave=False)):
        acc: dict[str, tuple[list[float], list[float]]] = {
            v: ([], []) for v in ("semidense", "stereo", "sparse")}
        for si, seed in enumerate(seeds):
            cfg = apply_overrides(condition(name, SimConfig()),
                                  ["planner.depth_source=true", *(sets or [])])
            fl = make_flight(cfg, seed=seed, distance=seconds * cfg.flight.speed + 5.0)
            K = fl.camera.K
            sd = SemiDenseDepth(cfg.semidense, K, (cfg.camera.height, cfg.camera.width))
            st = StereoDepth(cfg.stereo, K)
            sp = DepthFromMotion(cfg.perception, K)
            for k in range(skip + int(seconds * cfg.camera.fps)):
                obs = fl.observe()
                rgb_r, _ = fl.images.render_right(fl.data)
                gyro = fl.quad.state(fl.data)[3]
                right = fl.images.frame(rgb_r, obs.depth, obs.pose, gyro, float(fl.data.time),
                                        fault=False)
                gray = cv2.cvtColor(obs.image, cv2.COLOR_RGB2GRAY)
                gr = cv2.cvtColor(right, cv2.COLOR_RGB2GRAY)
                maps = {
                    "semidense": sd.update(gray, obs.pose),
                    "stereo": st.depth(gray, gr),
                }
                e = sp.update(gray, obs.pose)
                maps["sparse"] = sparse_to_map(e.uv, e.depth, obs.depth.shape)
                band = fl.nav.band_mask(obs.depth, obs.pose)
                if k >= skip:
                    for v, m in maps.items():
                        q = quality(m, obs.depth, band)
                        if q.band_pixels:
                            acc[v][0].append(q.coverage)
                            acc[v][1].append(q.rel_error)
                if picture and ci == 0 and si == 0 and k == picture_frame:
                    _depth_picture(picture, obs.image, obs.depth, maps, band, name)
                fl.fly_frame(obs)
            fl.close()
        out[name] = {
            v: dict(coverage=float(np.mean(c)) if c else float("nan"),
                    rel_error=float(np.nanmedian(e)) if np.isfinite(e).any() else float("nan"),
                    frames=len(c))
            for v, (c, e) in acc.items()
        }
        out[name]["true"] = dict(coverage=1.0, rel_error=0.0, frames=len(acc["stereo"][0]))
    return out


def _depth_picture(path: str, image: np.ndarray, depth: np.ndarray,
                   maps: dict[str, np.ndarray], band: np.ndarray, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [("camera", None), ("true", depth), *maps.items()]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.2 * len(panels), 2.9))
    for ax, (name, d) in zip(axes, panels):
        if d is None:
            ax.imshow(image)
            ax.contour(band, levels=[0.5], colors="yellow", linewidths=0.6)
            ax.set_title(f"{title}: camera (band: yellow)", fontsize=8)
        else:
            show = np.where(np.isfinite(d) & (d < 12.0), d, np.nan)
            if name == "sparse":  # one pixel per point: draw them larger
                import cv2

                filled = np.nan_to_num(show, nan=0.0).astype(np.float32)
                show = np.where(cv2.dilate(filled, np.ones((5, 5), np.uint8)) > 0,
                                cv2.dilate(filled, np.ones((5, 5), np.uint8)), np.nan)
            im = ax.imshow(show, cmap="turbo_r", vmin=0.0, vmax=12.0)
            cov = float(np.isfinite(d[band]).mean()) if band.any() else float("nan")
            ax.set_title(f"{name} (band coverage {cov:.2f})", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.colorbar(im, ax=axes, shrink=0.8, label="z-depth [m] (blank: none or > 12 m)")
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _write_json(path: str, figures: object) -> None:
    """``--json``: also write the figures to ``path`` (nothing when it is empty)."""
    if path:
        with open(path, "w") as fh:
            jsonio.dump(figures, fh, indent=1)


def main(args: argparse.Namespace) -> int:
    import faults
    from sim.forest.constants import CONDITIONS
    from sim.forest.record import rate_text

    tables = args.depth_table or args.paired_label_table or args.label_table or args.failure_table
    if not tables and args.seed < 0:
        raise InvalidParameterError(f"--seed must be a non-negative integer, got {args.seed}")
    check_runs((args.conditions or list(CONDITIONS)) if tables else [args.condition],
               args.seeds if tables else [args.seed], args.seconds, args.skip, args.set)
    own = [o for o, on in (("--failure-table", args.failure_table),
                           ("--depth-table", args.depth_table),
                           ("--compare", args.compare is not None)) if on]
    if args.depth and own:
        raise InvalidParameterError(f"--depth is not used by {own[0]} (it flies on its own "
                                    "depth sources); drop --depth")
    depth = args.depth or "semidense"
    if args.no_labels and args.compare is None:
        raise InvalidParameterError("--no-labels is an option of --compare; add --compare")
    if args.picture and not args.depth_table:
        raise InvalidParameterError("--picture is an option of --depth-table; add "
                                    "--depth-table")
    if args.compare:
        if set(args.compare) - set(DEPTH_SOURCES) or len(set(args.compare)) != len(args.compare):
            raise InvalidParameterError(f"--compare takes distinct depth sources of "
                                        f"{DEPTH_SOURCES}, got {args.compare}")
    if args.picture:
        output_file(args.picture, "--picture", suffixes=(".png",), parent_must_exist=True)
    if args.depth_table:
        conds = args.conditions or list(CONDITIONS)
        dv = depth_variants(conds, args.seeds, args.seconds, args.skip, args.picture,
                            sets=args.set)
        print("| condition | " + " | ".join(
            f"{v} coverage | {v} rel. error" for v in ("semidense", "stereo", "sparse"))
            + " | frames |")
        print("|---|" + "---|" * 7)
        for name, byv in dv.items():
            cells = " | ".join(f"{byv[v]['coverage']:.3f} | {byv[v]['rel_error']:.3f}"
                               for v in ("semidense", "stereo", "sparse"))
            print(f"| {name} | {cells} | {byv['stereo']['frames']} |")
        _write_json(args.json, dv)
        return 0
    if args.paired_label_table:
        import os

        from bench.forest_paired import paired_labels, summarize, table

        conds = args.conditions or [*CONDITIONS, "fault:motion_blur"]
        la = os.getloadavg()
        t0 = time.perf_counter()
        raw = paired_labels(conds, args.seeds, args.seconds, args.skip, depth, args.set)
        wall = time.perf_counter() - t0
        summ = summarize(raw)
        print(f"paired, depth source {depth}, seeds {args.seeds}, {raw['frames']} frames "
              f"per forest after {args.skip}, {raw['interventions']} interventions on the "
              f"routes; {raw['cpu_s']:.0f} s CPU, {wall:.0f} s wall, load "
              f"{la[0]:.1f} -> {os.getloadavg()[0]:.1f}")
        print("\n".join(table(summ)))
        _write_json(args.json, dict(summary=summ, raw=raw, wall_s=wall, seeds=args.seeds,
                                    depth=depth, sets=args.set))
        return 0
    if args.label_table:
        conds = args.conditions or list(CONDITIONS)
        lr = label_rates(conds, args.seeds, args.seconds, args.skip, depth, args.set)
        print(f"depth source: {depth}")
        print("| condition | depth-quality label | trajectory label | both | "
              "traj. label when depth ok | band coverage | band median rel. error | frames |")
        print("|---|---|---|---|---|---|---|---|")
        for name, lab in lr.items():
            print(f"| {name} | {rate_text(lab['depth_label_rate'])} | "
                  f"{rate_text(lab['trajectory_label_rate'])} | {rate_text(lab['both_rate'])} | "
                  f"{rate_text(lab['p_traj_given_depth_ok'])} | "
                  f"{rate_text(lab['band_coverage'])} | "
                  f"{rate_text(lab['band_rel_error'], '.3f')} | {lab['frames']} |")
        _write_json(args.json, lr)
        return 0
    if args.failure_table:
        conds = args.conditions or [*CONDITIONS, *(f"fault:{n}" for n in faults.names())]
        res = failure_rates(conds, args.seeds, args.seconds, args.skip, args.set)
        print("| condition | failure rate | median rel. error | mean coverage | frames |")
        print("|---|---|---|---|---|")
        for name, fr in res.items():
            print(
                f"| {name} | {rate_text(fr['failure_rate'])} | "
                f"{rate_text(fr['median_rel_error'], '.3f')} | "
                f"{rate_text(fr['mean_coverage'])} | {fr['frames']} |"
            )
        _write_json(args.json, res)
        return 0
    if args.compare is not None:
        rows = compare(args.compare or ["true", "stereo", "semidense"], args.condition,
                       args.seed, args.seconds, args.set,
                       (False,) if args.no_labels else (True, False))
        print("\n".join(compare_table(rows)))
        _write_json(args.json, rows)
        return 0
    r = throughput(args.condition, args.seed, args.seconds,
                   ([f"planner.depth_source={args.depth}"] if args.depth else []) + args.set)
    for k, v in r.items():
        print(f"{k:>18}: {v:.2f}" if isinstance(v, float) else f"{k:>18}: {v}")
    _write_json(args.json, r)
    return 0
