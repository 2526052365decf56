"""Grasp physics: a cube gripped off-centre turns in the hand with the fingertip contact
(executor.pad_contact="tip", one soft contact per pad with torsional friction), not with the
asset's flat box pads; the turn is measured from ground truth (hand_rotation_deg)."""

from __future__ import annotations

import numpy as np
import pytest

from sim.config import apply_overrides
from sim.errors import InvalidNameError
from sim.panda import PandaConfig
from sim.panda.episode import PandaSim, offset_detection
from sim.panda.types import Detection

# Low grip force, so that the torque of an off-centre cube's weight beats 2 x torsional
# friction x force (~2.8 mN m at 2 N); noslip so that static friction holds below it.
GRIP = ("executor.grip_force=2", "executor.noslip_iterations=5")
TIP = ("executor.pad_contact=tip", "executor.pad_tip_friction=[1.5,0.0007,0.0001]")
SEED, OFFSET = 0, 0.015  # [m] along the pad width (across the finger-closing axis)


def _off_centre(sim: PandaSim) -> tuple[float, str]:
    yaw = sim.run(SEED).grasp_yaw
    b = OFFSET * np.array([-np.sin(yaw), np.cos(yaw), 0.0])

    def shift(dets: dict[str, Detection | None], t: str) -> dict[str, Detection | None]:
        det = dets[t]
        assert det is not None
        dets[t] = offset_detection(det, cube=(float(b[0]), float(b[1]), 0.0))
        return dets

    res = sim.run(SEED, detection_transform=shift)
    assert res.measurements is not None
    return res.measurements.hand_rotation_deg, res.outcome.value


def test_off_centre_grasp_turns_with_fingertips_not_with_flat_pads() -> None:
    tip = PandaSim(apply_overrides(PandaConfig(), GRIP + TIP))
    assert tip.model.geom("left_finger_tip").priority == 1
    turned, _ = _off_centre(tip)
    box_turned, box_outcome = _off_centre(PandaSim(apply_overrides(PandaConfig(), GRIP)))
    assert turned > 8.0, turned
    assert box_turned < 4.0, box_turned
    assert box_outcome == "success", box_outcome


def test_unknown_pad_contact_lists_the_valid_ones() -> None:
    with pytest.raises(InvalidNameError, match="tip"):
        apply_overrides(PandaConfig(), ("executor.pad_contact=rubber",))


def test_free_grasp_yaw_keeps_an_open_finger_out_of_a_neighbouring_cylinder() -> None:
    # Paper profile, clean seed 163: the first grasp yaw puts the open left finger into the
    # red cylinder beside the blue cube; preferring a yaw whose approach clears the other
    # detected objects picks the perpendicular one.
    from sim.panda.config import profile_overrides

    base = (*profile_overrides("paper"), "scene.cylinder_radius=0.05")  # the layout it was found on
    off = PandaSim(apply_overrides(PandaConfig(), (*base,
                                                   "planner.approach_prefers_free_yaw=false")))
    on = PandaSim(apply_overrides(PandaConfig(), base))
    hit, free = off.run(163), on.run(163)
    assert hit.outcome.value == "collision", hit.outcome
    assert free.outcome.value == "success", free.outcome
    assert abs(abs(free.grasp_yaw - hit.grasp_yaw) - np.pi / 2) < 1e-6
