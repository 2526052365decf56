"""The forest flight frame by frame, with a recovery decision per frame.

The core of ``f2f/ForestFlight-v0`` (Gymnasium) and ``load("forest", "flight")``
(dm_control): no environment API here. One step flies one camera frame with the flight's
own planner (action 0), or one of the four recovery maneuvers to its end (actions 1-4,
``sim.forest.constants.MANEUVERS``). A crash ends the episode (the flight itself would
intervene and fly on); getting closer than the safety distance to a trunk is an
intervention (the vehicle is put back on a clear spot, as the flight does, reward -1).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from datagen.forest import make_flight
from f2f.errors import InvalidParameterError
from sim.forest import constants as C
from sim.forest.config import SimConfig, condition

ACTIONS: tuple[str, ...] = ("none", *C.MANEUVERS)  # action index -> what the vehicle does
CRASH_REWARD = -10.0
INTERVENTION_REWARD = -1.0
MAX_POINTS = 10_000.0  # bound of the point-count observations
POS_LIMIT = 1e4  # [m] bound of the position observation
SPEED_LIMIT = 50.0  # [m/s] bound of the speed observation


class FlightCore:
    """A forest flight driven one frame (or one maneuver) at a time."""

    def __init__(self, cond: str = "good", distance: float = 200.0, max_frames: int = 2000,
                 config: SimConfig | None = None) -> None:
        if max_frames < 1:
            raise InvalidParameterError(f"max_frames={max_frames} is not valid; valid: >= 1")
        self.cfg = config if config is not None else condition(cond)
        self.condition = cond
        self.distance = float(distance)
        self.max_frames = int(max_frames)
        self.flight: Any = None
        self.frames = 0
        self.over = True
        self.crashed = False
        self.last_image: np.ndarray | None = None
        self._last_obs: Any = None
        self.seed = 0

    def layout(self) -> dict[str, tuple[tuple[int, ...], Any, float, float]]:
        """Observation name -> (shape, dtype, low, high)."""
        cam = self.cfg.camera
        return {
            "rgb": ((int(cam.height), int(cam.width), 3), np.uint8, 0, 255),
            "n_points": ((), np.float32, 0.0, MAX_POINTS),  # depth-from-motion points
            "n_tracked": ((), np.float32, 0.0, MAX_POINTS),  # tracks that survived
            "position": ((3,), np.float32, -POS_LIMIT, POS_LIMIT),  # [m] world
            "yaw": ((), np.float32, -np.pi, np.pi),  # [rad]
            "speed": ((), np.float32, 0.0, SPEED_LIMIT),  # [m/s]
        }

    def close(self) -> None:
        if self.flight is not None:
            self.flight.close()
            self.flight = None

    def reset(self, seed: int) -> dict[str, Any]:
        self.close()
        self.seed = int(seed)
        self.flight = make_flight(self.cfg, self.seed, self.distance)
        self.frames = 0
        self.over = False
        self.crashed = False
        return self._observe_new()

    def _observe_new(self) -> dict[str, Any]:
        """Render and perceive the current frame (what the vehicle sees now)."""
        fl = self.flight
        obs = fl.observe()
        fl.monitor(obs.label)
        self._last_obs = obs
        self.last_image = obs.image
        return self.observation()

    def observation(self) -> dict[str, Any]:
        fl, obs = self.flight, self._last_obs
        lay = self.layout()
        vel = fl.data.qvel[fl.quad.vadr: fl.quad.vadr + 3]
        yaw = float(np.arctan2(np.sin(fl.yaw()), np.cos(fl.yaw())))
        return {
            "rgb": obs.image.copy(),
            "n_points": np.asarray(min(len(obs.estimate.depth), MAX_POINTS), np.float32),
            "n_tracked": np.asarray(min(obs.estimate.n_tracked, MAX_POINTS), np.float32),
            "position": np.clip(fl.pos(), -POS_LIMIT, POS_LIMIT).astype(np.float32),
            "yaw": np.asarray(np.clip(yaw, lay["yaw"][2], lay["yaw"][3]), np.float32),
            "speed": np.asarray(np.clip(float(np.linalg.norm(vel)), 0.0, SPEED_LIMIT),
                                np.float32),
        }

    def info(self) -> dict[str, Any]:
        lab = self._last_obs.label if self._last_obs is not None else None
        return {
            "seed": self.seed, "condition": self.condition, "frames": self.frames,
            "progress": float(self.flight.progress()) if self.flight is not None else 0.0,
            "perception_failed": bool(lab.failed) if lab is not None else False,
            "failure_reason": lab.reason if lab is not None else "",
            "crashed": self.crashed,
        }

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """(observation, reward, terminated, truncated, info); reward: meters gained along
        the route, ``CRASH_REWARD`` for a crash, ``INTERVENTION_REWARD`` per intervention."""
        if self.over or self.flight is None:
            raise InvalidParameterError("the flight is over: call reset() before step()")
        a = int(np.asarray(action))
        if not 0 <= a < len(ACTIONS):
            raise InvalidParameterError(
                f"action must be 0-{len(ACTIONS) - 1} ({', '.join(ACTIONS)}), got {a}"
            )
        fl = self.flight
        x0 = float(fl.progress())
        reward = 0.0
        extra: dict[str, Any] = {"action": ACTIONS[a]}
        if a == 0:
            fl.fly_frame(self._last_obs)
            self.frames += 1
            if fl.crashed():
                self.crashed = True
            elif fl.too_close():
                fl.intervene("too_close")
                reward += INTERVENTION_REWARD
                extra["intervention"] = "too_close"
        else:
            res = fl.run_maneuver(ACTIONS[a])
            self.frames += int(res.frames)
            self.crashed = bool(res.crashed)
            extra["maneuver"] = {"name": res.name, "recovered": bool(res.recovered),
                                 "frames": int(res.frames)}
            # As the flight resumes after a maneuver: a fresh perception buffer, the
            # reference where the vehicle is.
            fl.perception.reset()
            fl.fail_streak, fl.since_resume = 0, 0
            fl.ref_pos, fl.ref_heading, fl.ref_speed = fl.pos(), fl.yaw(), 0.0
        reward += float(fl.progress()) - x0
        obs = self._observe_new()
        terminated = self.crashed
        if terminated:
            reward += CRASH_REWARD
        truncated = not terminated and (self.frames >= self.max_frames
                                        or float(fl.progress()) >= self.distance)
        self.over = terminated or truncated
        return obs, float(reward), terminated, truncated, self.info() | extra

    # -- branching ---------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """The whole state: physics, flight (perception, RNG, fault stream), this episode."""
        if self.flight is None:
            raise InvalidParameterError("call reset() before get_state()")
        return {"flight": self.flight.snapshot(), "frames": self.frames, "over": self.over,
                "crashed": self.crashed, "obs": self._last_obs, "seed": self.seed}

    def set_state(self, state: dict[str, Any]) -> None:
        if self.flight is None or state.get("seed") != self.seed:
            raise InvalidParameterError(
                "set_state takes a state of this flight: reset(seed=...) to its seed first"
            )
        self.flight.restore(state["flight"])
        self.frames, self.over, self.crashed = state["frames"], state["over"], state["crashed"]
        self._last_obs = state["obs"]
        self.last_image = self._last_obs.image
