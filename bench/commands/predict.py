"""The paper's Fig. 5 pipeline on one sample: AEAD first, MFP only if the frame is abnormal.

Examples::

    f2f predict --aead runs/aead --mfp runs/mfp --data combination.h5 --index 17
    f2f predict --aead runs/aead --mfp runs/mfp --data blur.h5 --index 3 --json

The anomaly detector checks the acquired (faulty) wrist image. A normal frame means
"proceed" and the failure predictor is not run. An abnormal frame goes to MFP with the
masked image and the Waypoints2Img point images; a failure probability of at least
``--threshold`` (default 0.5) means "terminate", below it "proceed".
"""

from __future__ import annotations

import argparse
import json

from f2f.errors import InvalidParameterError
from f2f.paths import input_file
from learn.predict import predict
from learn.scores import set_threads


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--aead", required=True, help="AEAD run directory")
    parser.add_argument("--mfp", required=True, help="failure predictor run directory")
    parser.add_argument("--data", required=True, help="f2f HDF5 dataset")
    parser.add_argument("--index", type=int, required=True, help="sample row")
    parser.add_argument("--threshold", type=float, default=0.5,
                        help="terminate when the failure probability is at least this")
    parser.add_argument("--json", action="store_true", help="print JSON only")
    parser.add_argument("--threads", type=int, default=0)


def main(args: argparse.Namespace) -> int:
    input_file(args.data, "--data")
    if args.threads < 0:
        raise InvalidParameterError(f"--threads must be >= 0 (0: all cores), got {args.threads}")
    set_threads(args.threads)
    out = predict(args.aead, args.mfp, args.data, args.index, args.threshold)
    if args.json:
        print(json.dumps(out))
        return 0
    state = "abnormal" if out["abnormal"] else "normal"
    print(f"sample {out['index']}: frame {state} (AEAD anomaly score {out['anomaly_score']:.5f}, "
          f"threshold {out['anomaly_threshold']:.5f})")
    if out["mfp_run"]:
        print(f"  MFP failure probability {out['failure_probability']:.3f}")
    else:
        print("  MFP not run (normal frame)")
    print(f"  decision: {out['decision'].upper()}   (ground truth: fault "
          f"{out['fault_type']}, {'failure' if out['true_failure'] else 'success'})")
    print(json.dumps(out))
    return 0
