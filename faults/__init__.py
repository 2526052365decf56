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
    out = faults.corrupt(rgb, severity=3, corruption_name="fog", rng=rng)  # ImageNet-C's call
    faults.get_corruption_names("all")                       # ImageNet-C's 19 names
    t = faults.FaultTransform("snow", severity=2, seed=0)    # torchvision-v2-style transform

See docs/faults.md for every fault, its parameters and its severity table. Other packages
add faults through the ``f2f.faults`` entry-point group (``faults.load_plugins``).
"""

from faults import blur as _blur  # noqa: F401  (importing registers the faults)
from faults import digital as _digital  # noqa: F401
from faults import noise as _noise  # noqa: F401
from faults import photometric as _photometric  # noqa: F401
from faults import sensor as _sensor  # noqa: F401
from faults import temporal as _temporal  # noqa: F401
from faults import weather as _weather  # noqa: F401
from faults.base import (
    ENTRY_POINT_GROUP,
    SCALES,
    SEVERITIES,
    FaultSpec,
    ImageTransform,
    Param,
    Scale,
    apply,
    imagenet_names,
    load_plugins,
    make_transform,
    names,
    params_for,
    register,
    sample_params,
    spec,
)
from faults.errors import FaultPluginError
from faults.imagenet_c import CORRUPTIONS, corrupt, get_corruption_names
from faults.schedule import FaultEvent, FaultSchedule, camera_schedule, scale_pixel_params
from faults.transform import FaultTransform

__all__ = [
    "CORRUPTIONS",
    "SCALES",
    "ENTRY_POINT_GROUP",
    "SEVERITIES",
    "FaultPluginError",
    "FaultEvent",
    "FaultSchedule",
    "FaultSpec",
    "FaultTransform",
    "ImageTransform",
    "Param",
    "Scale",
    "apply",
    "camera_schedule",
    "corrupt",
    "get_corruption_names",
    "imagenet_names",
    "load_plugins",
    "make_transform",
    "names",
    "params_for",
    "register",
    "sample_params",
    "scale_pixel_params",
    "spec",
]
