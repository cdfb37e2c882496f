"""What the environments' restarts cost: a vector env whose episodes end early and often.

Two figures, each the median of ``--repeats`` runs:

- **restart**: ``Episodes._start`` of every vehicle at once (a mass restart: all N episodes
  truncated at the same step, as after a reset), against the same run's **baseline**, the draws
  alone made one vehicle at a time from Python (``Generator.random`` and ``integers``, what each
  vehicle's restart draws), so the ratio says what compiling the draws saved;
- **short episodes**: env-steps/s of Hover-v0 at N vehicles under uniform random actions in
  [-1, 1], which crash most vehicles within a second: many restarts at every step, as at the
  start of training.

Run: ``python benchmarks/bench_env_restarts.py [--sizes 64 4096] [--precision float32]``.
"""

from __future__ import annotations

import argparse

import numpy as np

try:
    import gymnasium
except ImportError:  # pragma: no cover - a one-line message for the missing extra
    raise SystemExit("bench_env_restarts needs the rl extra: pip install 'quadsim[rl]'") from None

import quadsim.envs  # noqa: F401  (registers the tasks)
from timing import median_seconds


def restart_figures(n: int, precision: str, repeats: int) -> tuple[float, float]:
    """Seconds of a mass restart of ``n`` vehicles, and of the baseline's draws."""
    envs = gymnasium.make_vec("quadsim/Hover-v0", num_envs=n, precision=precision,
                              vectorization_mode="vector_entry_point")  # fmt: skip
    envs.reset(seed=0)
    episodes = envs.unwrapped._episodes
    rows = np.arange(n)
    width = 12 + 2 * len(episodes.randomized)

    def python_draws():
        for generator in episodes.rngs:
            generator.random(width)
            if episodes.fleet.turbulent:
                generator.integers(0, 2**63)

    episodes._start(rows)  # compiled once before timing
    restart = median_seconds(lambda: episodes._start(rows), repeats)
    baseline = median_seconds(python_draws, repeats)
    envs.close()
    return restart, baseline


def short_episode_rate(n: int, precision: str, steps: int, repeats: int) -> tuple[float, float]:
    """Env-steps/s under random actions, and the mean number of restarts per step."""
    envs = gymnasium.make_vec("quadsim/Hover-v0", num_envs=n, precision=precision,
                              vectorization_mode="vector_entry_point")  # fmt: skip
    envs.reset(seed=0)
    rng = np.random.default_rng(1)
    shape = (steps, *envs.action_space.shape)
    actions = rng.uniform(-1.0, 1.0, shape).astype(envs.action_space.dtype)
    ended = [0]

    def run():
        for k in range(steps):
            _, _, terminated, truncated, _ = envs.step(actions[k])
            ended[0] += int(np.count_nonzero(terminated | truncated))

    run()  # compiled, and the episodes desynchronised, before timing
    ended[0] = 0
    seconds = median_seconds(run, repeats)
    envs.close()
    return n * steps / seconds, ended[0] / (steps * repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[64, 4096])
    parser.add_argument("--precision", choices=["float32", "float64"], default="float32")
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    print(f"quadsim/Hover-v0, {args.precision}; medians of {args.repeats} runs")
    print(
        "     N   restart of all (ms)   baseline draws (ms)   ratio   short episodes "
        "(env-steps/s)   restarts per step"
    )
    for n in args.sizes:
        restart, baseline = restart_figures(n, args.precision, args.repeats)
        rate, restarts = short_episode_rate(n, args.precision, args.steps, args.repeats)
        print(
            f"{n:6d}   {restart * 1e3:19.3f}   {baseline * 1e3:19.3f}   "
            f"{baseline / restart:5.2f}   {rate:28.3g}   {restarts:17.1f}"
        )


if __name__ == "__main__":
    main()
