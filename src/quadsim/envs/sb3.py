"""Stable-Baselines3's ``VecEnv`` on a same-step :class:`~quadsim.envs.QuadsimVectorEnv`.

SB3 (``pip install stable-baselines3``, which brings PyTorch; neither is a
dependency of quadsim) steps its environments through its own ``VecEnv``: a finished
environment is reset within the step, its last observation passed as
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` set when
the time limit alone ended it. :func:`sb3_vec_env` wraps a vector environment in
Gymnasium's same-step autoreset, which does exactly that, all vehicles still in one
compiled call per step::

    from stable_baselines3 import PPO
    from quadsim.envs import sb3_vec_env

    venv = sb3_vec_env("quadsim/Hover-v0", num_envs=64)
    PPO("MlpPolicy", venv).learn(100_000)

SB3 is imported inside :func:`sb3_vec_env` only, so importing this module needs
Gymnasium alone.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from quadsim.io.table_reader import describe

#: What to install without SB3, in one line.
MISSING_SB3 = "the Stable-Baselines3 adapter needs stable-baselines3: pip install stable-baselines3"


def sb3_vec_env(vector_env_or_id: VectorEnv | str, **keywords):
    """A Stable-Baselines3 ``VecEnv`` stepping a Gymnasium vector environment.

    Parameters
    ----------
    vector_env_or_id : gymnasium.vector.VectorEnv or str
        A vector environment in same-step autoreset (``metadata["autoreset_mode"]`` is
        ``AutoresetMode.SAME_STEP``), such as a ``QuadsimVectorEnv`` made with
        ``autoreset_mode="SameStep"``; or an id such as ``"quadsim/Hover-v0"``, made by
        ``gymnasium.make_vec`` with ``vectorization_mode="vector_entry_point"``,
        ``autoreset_mode=AutoresetMode.SAME_STEP`` and ``keywords``.
    **keywords
        With an id: ``num_envs`` and the environments' keywords (docs/rl.md).

    Returns
    -------
    stable_baselines3.common.vec_env.VecEnv
        Its ``reset()`` gives the observations (num_envs, n), float32; ``step``
        (``step_async`` then ``step_wait``) the observations, rewards (float32), dones
        (terminated or truncated) and one info dict per vehicle: the vector env's
        entries of that vehicle, ``"TimeLimit.truncated"`` (truncated and not
        terminated) and, for a vehicle whose episode ended, its last observation
        ``"terminal_observation"`` and its last info; the new episode's info is then in
        ``reset_infos``. ``seed(s)`` seeds vehicle i with s + i at the next ``reset()``.
        The vehicles are not separate objects: ``get_attr``, ``set_attr`` and
        ``env_method`` act on the vector env once, whatever the indices, and give its
        answer for each index asked.

    Raises
    ------
    ImportError
        Without SB3, in one line: what to install.
    ValueError
        For an environment not in same-step autoreset, or keywords with an environment.
    """
    try:
        from stable_baselines3.common.vec_env import VecEnv
    except ImportError:
        raise ImportError(MISSING_SB3) from None
    if isinstance(vector_env_or_id, str):
        keywords = {"autoreset_mode": AutoresetMode.SAME_STEP, **keywords}
        vector_env = gymnasium.make_vec(
            vector_env_or_id, vectorization_mode="vector_entry_point", **keywords
        )
    elif isinstance(vector_env_or_id, VectorEnv):
        if keywords:
            raise ValueError(f"keywords {sorted(keywords)} are for an id; the environment "
                             "given is made already")  # fmt: skip
        vector_env = vector_env_or_id
    else:
        raise ValueError("sb3_vec_env takes a Gymnasium vector environment or an id, got "
                         f"{describe(vector_env_or_id)}")  # fmt: skip
    mode = vector_env.metadata.get("autoreset_mode")
    if mode is not AutoresetMode.SAME_STEP:
        raise ValueError("SB3 resets a finished environment within its step: the vector env "
                         f"must be in autoreset_mode=AutoresetMode.SAME_STEP, not "
                         f"{mode}")  # fmt: skip
    return _adapter(VecEnv)(vector_env)


def _per_vehicle(infos: dict, rows) -> list[dict]:
    """The entries of vehicles ``rows`` of vector ``infos`` (arrays over the vehicles, or
    dicts of them), one dict each, without Gymnasium's masks and final entries."""
    split = [{} for _ in rows]
    for key, value in infos.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        entries = _per_vehicle(value, rows) if isinstance(value, dict) else value[rows]
        for info, entry in zip(split, entries, strict=True):
            info[key] = entry
    return split


def _adapter(base: type) -> type:
    """The adapter class on SB3's ``VecEnv`` ``base`` (imported by :func:`sb3_vec_env`)."""

    class QuadsimSB3VecEnv(base):
        """A Gymnasium vector environment in same-step autoreset as SB3's ``VecEnv``
        (see :func:`sb3_vec_env`)."""

        def __init__(self, vector_env: VectorEnv) -> None:
            self.vector_env = vector_env
            self._actions = None
            super().__init__(vector_env.num_envs, vector_env.single_observation_space,
                             vector_env.single_action_space)  # fmt: skip

        def reset(self):
            # SB3's seed() leaves one seed per vehicle (or None) for the next reset.
            seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
            obs, infos = self.vector_env.reset(seed=seeds)
            self.reset_infos = _per_vehicle(infos, np.arange(self.num_envs))
            self._reset_seeds()
            self._reset_options()  # the environments take no options
            return obs

        def step_async(self, actions: np.ndarray) -> None:
            self._actions = actions

        def step_wait(self):
            obs, rewards, terminated, truncated, infos = self.vector_env.step(self._actions)
            step_infos = _per_vehicle(infos, np.arange(self.num_envs))
            if "final_obs" in infos:
                ended = np.flatnonzero(infos["_final_obs"])
                finals = _per_vehicle(infos["final_info"], ended)
                for row, final in zip(ended, finals, strict=True):
                    self.reset_infos[row] = step_infos[row]
                    final["terminal_observation"] = infos["final_obs"][row]
                    step_infos[row] = final
            for row, info in enumerate(step_infos):
                info["TimeLimit.truncated"] = bool(truncated[row] and not terminated[row])
            return obs, rewards.astype(np.float32), terminated | truncated, step_infos

        def close(self) -> None:
            self.vector_env.close()

        def get_attr(self, attr_name: str, indices=None) -> list[Any]:
            value = getattr(self.vector_env, attr_name)
            return [value for _ in self._get_indices(indices)]

        def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
            setattr(self.vector_env, attr_name, value)

        def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs):
            result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
            return [result for _ in self._get_indices(indices)]

        def env_is_wrapped(self, wrapper_class: type, indices=None) -> list[bool]:
            # The vehicles are rows of one environment, wrapped by no Gymnasium wrapper.
            return [False for _ in self._get_indices(indices)]

    return QuadsimSB3VecEnv
