"""The paper's own numbers (real robot, Tables II and III), set beside the benchmark's."""

from __future__ import annotations

from typing import Final

# Table II: (precision, recall, F1) [%] per dataset, and inference ms per batch of 64 on an
# Nvidia GeForce RTX 3050 Laptop GPU.
TABLE2: Final[dict[str, dict[str, tuple[float, float, float]]]] = {
    "fino": {"blur": (94.52, 99.40, 96.90), "noise": (84.19, 81.92, 83.04),
             "combination": (60.17, 98.90, 74.82)},
    "paad": {"blur": (100.00, 95.86, 97.88), "noise": (79.05, 89.69, 84.03),
             "combination": (96.33, 89.61, 92.85)},
    "cui": {"blur": (98.85, 98.56, 98.70), "noise": (67.59, 92.43, 78.08),
            "combination": (92.50, 86.85, 89.59)},
    "mfp": {"blur": (100.00, 98.02, 99.00), "noise": (87.75, 87.75, 87.75),
            "combination": (94.50, 93.72, 94.11)},
}
INFERENCE_MS: Final[dict[str, float]] = {"fino": 334.37, "paad": 175.60, "cui": 105.54,
                                         "mfp": 13.38}
# Table III (Combination): (precision, recall, F1) [%].
TABLE3: Final[dict[str, tuple[float, float, float]]] = {
    "mfp_rgb": (93.17, 90.02, 91.56),
    "mfp_rgb_mask": (91.67, 93.86, 92.75),
    "mfp_rgb_point": (93.17, 94.27, 93.71),
    "mfp_no_w2i": (93.17, 92.24, 92.70),
    "mfp": (94.50, 93.72, 94.11),
}
# Which paper row a registry name is reported against (variants of one baseline share it).
PAPER_ROW: Final[dict[str, str]] = {"mfp": "mfp", "fino": "fino", "paad": "paad",
                                    "paad_frozen": "paad", "cui": "cui", "cui_flatten": "cui"}
LABELS: Final[dict[str, str]] = {
    "mfp": "MFP", "fino": "FINO-Net", "paad": "PAAD (from scratch)",
    "paad_frozen": "PAAD (frozen backbone)", "paad_backbone": "PAAD backbone alone (RGB)",
    "cui": "Cui et al. (pooled)", "cui_flatten": "Cui et al. (flatten)",
    "mfp_rgb": "RGB image only", "mfp_rgb_mask": "RGB + masked image",
    "mfp_rgb_point": "RGB + point image", "mfp_no_w2i": "w/o Waypoints2Img",
}
DATASETS: Final[tuple[str, ...]] = ("blur", "noise", "combination")
DATASET_LABELS: Final[dict[str, str]] = {"blur": "Blur", "noise": "Noise",
                                         "combination": "Combination (Blur + Noise)"}
