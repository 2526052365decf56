"""Exports of f2f datasets to the formats robot-learning users already read: Hugging Face
``datasets`` parquet (:mod:`datagen.export.hf`) and the LeRobot v3 layout
(:mod:`datagen.export.lerobot`). Both are optional extras (``pip install 'f2f[hf]'``,
``'f2f[lerobot]'``); images stay lossless (PNG) in both: lossy video destroys the paper's
noise fault (docs/export.md)."""
