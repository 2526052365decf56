"""Environments of both scenes for RL and robot-learning users.

Gymnasium (``pip install 'f2f[gym]'``), registered on import::

    import gymnasium as gym
    import datagen.envs  # registers the f2f/ ids
    env = gym.make("f2f/ColorMatchDecision-v0", preset="blur")
    env = gym.make("f2f/ColorMatchMonitor-v0", preset="noise")
    env = gym.make("f2f/ForestFlight-v0", condition="glare")

dm_control (``pip install 'f2f[dmc]'``): ``datagen.envs.dmc.load("panda", "monitor")`` and
``load("forest", "flight")``, ``dm_control.rl.control.Environment`` over the same physics.
The one-step ``dm_env`` game stays ``sim.panda.env.ColorMatchEnv``.

They live in ``datagen`` (above ``sim`` and ``faults``), because they build what ``sim``
takes from its callers: an image transform from a fault preset and a sample seed, exactly as
``f2f generate`` does, so ``reset(seed=s)`` replays dataset row ``seed == s``.
docs/envs.md has a random-policy script for each.
"""

from __future__ import annotations

IDS: dict[str, str] = {
    "f2f/ColorMatchDecision-v0": "datagen.envs.color_match:ColorMatchDecisionEnv",
    "f2f/ColorMatchMonitor-v0": "datagen.envs.color_match:ColorMatchMonitorEnv",
    "f2f/ForestFlight-v0": "datagen.envs.forest:ForestFlightEnv",
}


def register() -> None:
    """Register the ``f2f/`` ids with Gymnasium (idempotent; a no-op without Gymnasium)."""
    try:
        import gymnasium
    except ImportError:
        return
    for env_id, entry in IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry, disable_env_checker=False)


register()
