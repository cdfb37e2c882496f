"""Gymnasium environments: ``quadsim/Hover-v0``, ``quadsim/Waypoints-v1``, ``quadsim/Track-v0``.

Importing this package registers them (it needs the ``rl`` extra,
``pip install 'quadsim[rl]'``)::

    import gymnasium
    import quadsim.envs

    env = gymnasium.make("quadsim/Hover-v0", vehicle="crazyflie2", action_mode="thrust_rates")
    envs = gymnasium.make_vec("quadsim/Hover-v0", num_envs=4096,
                              vectorization_mode="vector_entry_point")

See docs/rl.md and :mod:`quadsim.envs.environments` for the keywords, the
observation, the reward and the terminations; :func:`sb3_vec_env` gives
Stable-Baselines3's ``VecEnv`` on a vector env (SB3 is no dependency).
"""

from __future__ import annotations

import gymnasium

from quadsim.envs.environments import QuadsimEnv, QuadsimVectorEnv, make_env, make_vector_env
from quadsim.envs.sb3 import sb3_vec_env
from quadsim.envs.tasks import TASKS

__all__ = ["TASKS", "QuadsimEnv", "QuadsimVectorEnv", "ids", "sb3_vec_env"]


def ids() -> list[str]:
    """The registered environment ids."""
    return [task.id for task in TASKS.values()]


for _name, _task in TASKS.items():
    if _task.id not in gymnasium.registry:
        gymnasium.register(
            id=_task.id,
            entry_point=make_env(_name),
            vector_entry_point=make_vector_env(_name),
            disable_env_checker=False,
        )
