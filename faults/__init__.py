"""f2f camera faults: the first paper's blur and noise, ImageNet-C's camera family, sensor
faults, and their injection into frame streams.

Every fault is a pure function of (uint8 image, parameters, ``np.random.Generator``)::

    import numpy as np, faults
    rng = np.random.default_rng(0)
    faults.names()                                           # every registered fault
    out = faults.apply(rgb, "blur", k=60)                    # the paper's box blur
    out = faults.apply(rgb, "gaussian_noise", rng=rng, sigma=2.0, mode="uint8_wrap")
    p = faults.params_for("defocus_blur", 3)                 # severity 1-5 -> parameters
    p = faults.sample_params("blur", rng, k=(50, 70))         # the paper's K ~ U{50..70}
    transform = faults.make_transform("blur", k=60)          # episode image_transform hook
    sched = faults.FaultSchedule([faults.FaultEvent("dropped_frame", probability=0.1)], seed=0)

See docs/faults.md for every fault, its parameters and its severity table.
"""

from faults import blur as _blur  # noqa: F401  (importing registers the faults)
from faults import digital as _digital  # noqa: F401
from faults import noise as _noise  # noqa: F401
from faults import photometric as _photometric  # noqa: F401
from faults import sensor as _sensor  # noqa: F401
from faults import temporal as _temporal  # noqa: F401
from faults.base import (
    SEVERITIES,
    FaultSpec,
    ImageTransform,
    Param,
    apply,
    make_transform,
    names,
    params_for,
    sample_params,
    spec,
)
from faults.schedule import FaultEvent, FaultSchedule, camera_schedule, scale_pixel_params

__all__ = [
    "SEVERITIES",
    "FaultEvent",
    "FaultSchedule",
    "FaultSpec",
    "ImageTransform",
    "Param",
    "apply",
    "camera_schedule",
    "make_transform",
    "names",
    "params_for",
    "sample_params",
    "scale_pixel_params",
    "spec",
]
