"""Train Stable-Baselines3's PPO on ``quadsim/Hover-v0`` through the adapter, and measure it.

Needs stable-baselines3 (which brings PyTorch); quadsim does not install either, and
without them the script says what to install and exits with status 2. The vector env
(``num_envs`` vehicles in one compiled call per step, same-step autoreset) is wrapped by
:func:`quadsim.envs.sb3_vec_env`, then by SB3's own ``VecCheckNan`` (raising on a
NaN or an infinity in the actions or the observations) and ``VecMonitor`` (the episode
returns that PPO logs). The script prints:

* the stepping rate of that stack with random actions (env-steps/s, no learning), and
  of the same stack on SB3's ``DummyVecEnv`` of as many single environments
  (``gymnasium.make``: one compiled call per vehicle and step), for comparison;
* the mean return of the first episode from 64 fixed starts, flown by PPO's
  deterministic policy before and after learning and by the hover action alone;
* during learning, after each rollout, the mean return and length of the last 100
  episodes that ended (VecMonitor's), and at the end the learning's rate (env-steps/s,
  PPO's updates included).

Run from the repository::

    PYTHONPATH=src python examples/sb3_hover.py [--timesteps 50000] [--num-envs 64]
        [--n-steps 64] [--seed 0] [--threads 1] [--torch-threads 1]

docs/rl.md quotes a run of it.
"""

from __future__ import annotations

import argparse
import functools
import sys
import time

import numpy as np

#: Starts of the evaluation (vehicle i from the seed EVAL_SEED + i), never trained on.
EVAL_SEED = 2**30
EVAL_STARTS = 64


def parse(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--timesteps", type=int, default=50_000, help="env-steps to learn")
    parser.add_argument("--num-envs", type=int, default=64, help="vehicles of the vector env")
    parser.add_argument("--n-steps", type=int, default=64, help="PPO's steps per env a rollout")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="the environments' numba threads")
    parser.add_argument("--torch-threads", type=int, default=1, help="PyTorch's threads")
    parser.add_argument("--rate-steps", type=int, default=500,
                        help="steps of the stepping rate's measurement")  # fmt: skip
    return parser.parse_args(argv)


def first_returns(venv, act) -> np.ndarray:
    """The return of each vehicle's first episode from the evaluation's starts, flown by
    ``act`` (observations -> actions) on the SB3 ``venv``."""
    venv.seed(EVAL_SEED)
    obs = venv.reset()
    returns = np.zeros(venv.num_envs)
    running = np.ones(venv.num_envs, dtype=bool)
    while running.any():
        obs, rewards, dones, _ = venv.step(act(obs))
        returns += np.where(running, rewards, 0.0)
        running &= ~dones
    return returns


def stepping_rate(venv, actions: np.ndarray, seed: int) -> float:
    """Env-steps per second of the SB3 ``venv`` stepping ``actions`` (steps, N, 4), the
    first step (which may compile) left out."""
    venv.seed(seed)
    venv.reset()
    venv.step(actions[0])
    start = time.perf_counter()
    for step_actions in actions[1:]:
        venv.step(step_actions)
    return (len(actions) - 1) * actions.shape[1] / (time.perf_counter() - start)


def main(argv=None) -> int:
    args = parse(argv)
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor
    except ImportError:
        print("this example needs Stable-Baselines3: pip install stable-baselines3",
              file=sys.stderr)  # fmt: skip
        return 2
    import gymnasium
    import stable_baselines3

    from quadsim.envs import sb3_vec_env

    torch.set_num_threads(args.torch_threads)
    print(f"stable-baselines3 {stable_baselines3.__version__}, torch {torch.__version__}, "
          f"gymnasium {gymnasium.__version__}; Hover-v0, {args.num_envs} vehicles, "
          f"{args.threads} numba thread(s), {args.torch_threads} torch thread(s)")  # fmt: skip
    keywords = {"num_envs": args.num_envs, "threads": args.threads}
    venv = VecMonitor(VecCheckNan(sb3_vec_env("quadsim/Hover-v0", **keywords),
                                  raise_exception=True))  # fmt: skip
    evaluation = sb3_vec_env("quadsim/Hover-v0", num_envs=EVAL_STARTS, threads=args.threads)
    hover = evaluation.vector_env.hover_action

    rng = np.random.default_rng(args.seed)
    actions = rng.uniform(-1.0, 1.0, (args.rate_steps, args.num_envs, 4)).astype(np.float32)
    rate = stepping_rate(venv, actions, args.seed)
    print(f"stepping VecMonitor(VecCheckNan(adapter)), random actions: {rate:.3g} env-steps/s")
    single = functools.partial(gymnasium.make, "quadsim/Hover-v0", threads=args.threads)
    dummy = VecMonitor(VecCheckNan(DummyVecEnv([single] * args.num_envs), raise_exception=True))
    rate = stepping_rate(dummy, actions[: max(2, len(actions) // 5)], args.seed)
    print(f"stepping the same on DummyVecEnv of {args.num_envs} single envs: "
          f"{rate:.3g} env-steps/s")  # fmt: skip
    dummy.close()

    model = PPO("MlpPolicy", venv, n_steps=args.n_steps, batch_size=1024, seed=args.seed,
                device="cpu", verbose=0)  # fmt: skip

    def policy(obs):
        return model.predict(obs, deterministic=True)[0]

    before = first_returns(evaluation, policy).mean()
    hovering = first_returns(evaluation, lambda obs: np.repeat(hover[None], len(obs), 0)).mean()

    class Progress(BaseCallback):
        """Prints VecMonitor's mean return and length of the last 100 episodes, per rollout."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            episodes = self.model.ep_info_buffer
            if episodes:
                mean_return = np.mean([e["r"] for e in episodes])
                mean_length = np.mean([e["l"] for e in episodes])
                print(
                    f"  {self.num_timesteps:7d} steps: mean return {mean_return:7.2f}, "
                    f"mean length {mean_length:6.1f} (last {len(episodes)} episodes)"
                )

    start = time.perf_counter()
    model.learn(args.timesteps, callback=Progress())
    elapsed = time.perf_counter() - start
    print(
        f"learning: {model.num_timesteps} env-steps in {elapsed:.1f} s, "
        f"{model.num_timesteps / elapsed:.3g} env-steps/s (PPO's updates included)"
    )
    after = first_returns(evaluation, policy).mean()
    print(
        f"mean first-episode return on {EVAL_STARTS} unseen starts (of 500): before "
        f"learning {before:.2f}, after {after:.2f}; the hover action {hovering:.2f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
