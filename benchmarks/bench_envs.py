"""Environment steps per second of quadsim's vector env, against Gymnasium's SyncVectorEnv.

Each row steps ``quadsim/Hover-v0`` (Crazyflie 2.x, rotors with their lag, drag,
the ground; quaternion body; actions "thrust_rates") at 100 Hz control, 10
plant steps of 1 ms per env step, with actions drawn around the hover action
(episodes end and autoreset as in training), and prints env-steps per second
(one vehicle advanced by one env step), the median of ``--repeats`` runs of
``--steps`` steps:

* ``native``: ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``,
  every vehicle stepped and observed (observations, rewards, terminations) in one
  compiled call;
* ``sync``: Gymnasium's ``SyncVectorEnv`` of the single environment (one Python
  ``step`` per vehicle), the baseline, measured in the same run;
* ``rotorpy``: RotorPy 3.0's batched ``QuadrotorEnv`` where it installs. It is not a
  dependency of quadsim, and it needs PyTorch and stable-baselines3 (on Linux PyPI's
  PyTorch brings gigabytes of CUDA wheels): the script says when it is missing.

Both precisions of the native env (``precision="float64"``, the default, and
``"float32"``, docs/rl.md) are timed in alternating rounds; the ratio columns are float64
over sync and float32 over float64 at the same N. ``--split`` adds, for the native
env at each N and precision, where one env step's time goes (:func:`split`): the compiled control
samples, the compiled plant steps, the compiled observation (with the reward and the
terminations; in the same call) and the Python around them. The peers (crazyflow, PyFlyt)
are measured in the same run by the sibling ``bench_env_peers.py``. ``--observation imu``
or ``estimate`` observes the vehicle's onboard sensors or the ESKF's estimate (docs/rl.md): the
Crazyflie's own IMU (its BMI088 preset) at the control rate and motion capture at
100 Hz (:data:`SENSORS`). Usage::

    python benchmarks/bench_envs.py [--sizes 1 64 4096] [--steps S] [--repeats R]
                                    [--observation truth|imu|estimate] [--split]

Prints figures; asserts nothing. The target of issue 16 is >= 1e7 env-steps/s at N = 4096.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import statistics
import time

import gymnasium
import numpy as np

import quadsim.envs  # noqa: F401  (registers the ids)

ENV_ID = "quadsim/Hover-v0"
#: The onboard sensors of ``--observation imu`` and ``estimate``.
SENSORS = {"imu": {"rate": 100.0}, "mocap": {"rate": 100.0, "position_noise": 0.001,
                                              "attitude_noise": 0.003}}  # fmt: skip


def actions_for(envs, steps: int, seed: int = 0) -> np.ndarray:
    """``steps`` batches of actions: the hover action plus uniform noise of +-0.1."""
    hover = envs.unwrapped.hover_action if hasattr(envs, "unwrapped") else envs.hover_action
    rng = np.random.default_rng(seed)
    noise = rng.uniform(-0.1, 0.1, (steps, envs.num_envs, 4))
    return np.clip(hover + noise, -1.0, 1.0).astype(np.float32)


def steps_per_second(envs, steps: int, repeats: int) -> float:
    """Median env-steps per second of ``steps`` steps, after one untimed run (compile, caches)."""
    return rates_alternating([envs], steps, repeats)[0]


def rates_alternating(all_envs: list, steps: int, repeats: int) -> list[float]:
    """:func:`steps_per_second` of each of ``all_envs``, timed in alternating rounds (one
    run of each per round), so that a change of the machine's load shifts them alike."""
    actions = [actions_for(envs, steps) for envs in all_envs]
    for envs, chosen in zip(all_envs, actions, strict=True):
        envs.reset(seed=0)
        for k in range(min(steps, 5)):
            envs.step(chosen[k])
    rates = [[] for _ in all_envs]
    for _ in range(repeats):
        for envs, chosen, rate in zip(all_envs, actions, rates, strict=True):
            envs.reset(seed=0)
            start = time.perf_counter()
            for k in range(steps):
                envs.step(chosen[k])
            rate.append(envs.num_envs * steps / (time.perf_counter() - start))
    return [statistics.median(rate) for rate in rates]


class _Timed:
    """A callable that adds the seconds each call of ``function`` takes to :attr:`seconds`."""

    def __init__(self, function):
        self.function, self.seconds = function, 0.0

    def __call__(self, *args, **keywords):
        start = time.perf_counter()
        result = self.function(*args, **keywords)
        self.seconds += time.perf_counter() - start
        return result


def split(n: int, steps: int, repeats: int, observation: str = "truth",
          precision: str = "float64") -> dict:  # fmt: skip
    """Seconds per env step of the native env at ``n`` vehicles, by part (medians).

    The fleet's compiled step (``Fleet.advance``: one control sample, ``substeps`` plant
    steps and the observation of every vehicle) is timed call by call inside ``envs.step``;
    the rest of ``envs.step`` is Python. The fleet's step is timed again with one plant step
    per period (``substeps = 1``, the same control sample): the plant's share is the
    difference scaled to ``substeps`` steps. It is timed a third time with the observation
    off (``Seen.on``), whose share is the difference; the control's is the remainder.
    Timing only: a period of one plant step flies another flight, and a step that does not
    observe ends no episode.
    """
    envs = native(n, observation, precision)
    episodes = envs.unwrapped._episodes
    fleet = episodes.fleet
    fleet.advance = _Timed(fleet.advance)
    actions = actions_for(envs, steps)
    substeps, seen = fleet.substeps, fleet.seen

    def run(plant_steps: int, observing: bool = True) -> tuple[float, float]:
        fleet.substeps = plant_steps
        fleet.seen = seen._replace(on=observing)
        envs.reset(seed=0)
        for k in range(min(steps, 5)):
            envs.step(actions[k])
        fleet.advance.seconds = 0.0
        start = time.perf_counter()
        for k in range(steps):
            envs.step(actions[k])
        whole = time.perf_counter() - start
        fleet.substeps, fleet.seen = substeps, seen
        return whole / steps, fleet.advance.seconds / steps

    # In alternating rounds, so that a change of the machine's load shifts all alike.
    rounds = [(run(substeps), run(1), run(substeps, observing=False)) for _ in range(repeats)]
    whole, stepped = (statistics.median(part) for part in
                      zip(*(full for full, _, _ in rounds), strict=True))  # fmt: skip
    stepped_once = statistics.median(one[1] for _, one, _ in rounds)
    unobserved = statistics.median(blind[1] for _, _, blind in rounds)
    plant = (stepped - stepped_once) * substeps / (substeps - 1)
    observed = stepped - unobserved
    return {"whole": whole, "control": stepped - plant - observed, "plant": plant,
            "observation": observed, "python": whole - stepped}  # fmt: skip


def _keywords(observation: str) -> dict:
    if observation == "truth":
        return {}
    return {"observation": observation, "scenario": {"sensors": SENSORS}}


def native(n: int, observation: str = "truth", precision: str = "float64"):
    return gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                              precision=precision, **_keywords(observation))  # fmt: skip


def sync(n: int, observation: str = "truth"):
    envs = gymnasium.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync",
                              **_keywords(observation))  # fmt: skip
    envs.hover_action = envs.envs[0].unwrapped.hover_action
    return envs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 4096])
    parser.add_argument("--steps", type=int, default=200, help="env steps per timed run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument(
        "--sync-steps", type=int, default=20,
        help="env steps per timed run of the SyncVectorEnv baseline (it is slow at large N)",
    )  # fmt: skip
    parser.add_argument("--observation", choices=("truth", "imu", "estimate"), default="truth")
    parser.add_argument("--split", action="store_true",
                        help="also print where the native env's step time goes")  # fmt: skip
    args = parser.parse_args()
    print(f"{ENV_ID}: 100 Hz control, 10 plant steps of 1 ms per env step, observing the "
          f"{args.observation}; median of {args.repeats} runs, the precisions in alternating "
          "rounds; env-steps/s")  # fmt: skip
    print(f"{'N':>6} {'native float64':>16} {'native float32':>16} {'sync':>10} "
          f"{'float64/sync':>13} {'float32/float64':>16}")  # fmt: skip
    for n in args.sizes:
        wide, narrow = rates_alternating([native(n, args.observation, "float64"),
                                          native(n, args.observation, "float32")],
                                         args.steps, args.repeats)  # fmt: skip
        baseline = sync(n, args.observation)
        slow = steps_per_second(baseline, args.sync_steps, args.repeats)
        # Closed and collected before the next row: the baseline's N single environments
        # would otherwise stay in this process while the next rows and the split are timed.
        baseline.close()
        del baseline
        gc.collect()
        print(f"{n:>6} {wide:>16.3g} {narrow:>16.3g} {slow:>10.3g} {wide / slow:>13.1f} "
              f"{narrow / wide:>16.2f}")  # fmt: skip
    if args.split:
        print("\nwhere one native env step goes (ms per step of all N vehicles; share of it)")
        parts = ("control", "plant", "observation", "python")
        print(f"{'N':>6} {'precision':>9} {'step':>9}" + "".join(f"{p:>20}" for p in parts))
        for n in args.sizes:
            for precision in ("float64", "float32"):
                times = split(n, args.steps, args.repeats, args.observation, precision)
                cells = "".join(f"{1e3 * times[p]:>11.3f} ({times[p] / times['whole']:>4.0%})"
                                for p in parts)  # fmt: skip
                print(f"{n:>6} {precision:>9} {1e3 * times['whole']:>9.3f}{cells}")
    missing = [name for name in ("rotorpy", "torch", "stable_baselines3")
               if importlib.util.find_spec(name) is None]  # fmt: skip
    if missing:
        print(f"rotorpy: not measured ({', '.join(missing)} not installed; quadsim depends on "
              "none of them)")  # fmt: skip
    else:  # pragma: no cover - not installed on the project's machines
        print("rotorpy: installed, but its batched environment is not wired into this script")


if __name__ == "__main__":
    main()
