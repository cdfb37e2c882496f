"""Learn a policy for a quadsim task with the cross-entropy method, then replay it.

``--task`` picks the environment: ``Hover`` (the default, ``quadsim/Hover-v0``: reach
and hold a point), ``Waypoints`` (visit four points in order) or ``Track`` (follow a
figure-eight); :data:`quadsim.envs.tasks.TASKS` defines them. The policy is the same for
the three: the observation's first entries are the errors to the task's target of the
moment (the point, the next waypoint, the trajectory's point and velocity), so a policy
that flies to its target flies every task.

The policy is a small NumPy function of the observation: the position and
velocity errors turned into the body frame, the tilt (the Earth's z axis in the
body frame, two entries) and the body rates, 11 features, then a linear map
(``--hidden 0``, the default, 48 parameters) or one tanh layer of ``--hidden``
units, and a tanh output added to the hover action (clipped to [-1, 1]). The
body-frame features make it blind to the heading, which the reward ignores
and the start draws uniformly, so a linear map can fly every start.

The cross-entropy method (CEM) draws ``--population`` parameter vectors from a
Gaussian per generation (the first is the Gaussian's mean itself), flies each
for ``--episodes`` episodes, all of them in one vector environment of
``population x episodes`` vehicles stepped in one compiled call, and refits the
Gaussian to the best ``--elite`` fraction. Every candidate of a generation flies
the same starts (the same seeds), so they are ranked on equal terms; each
generation draws new ones. A candidate's return is the sum of the rewards of
its first episode (at most ``--steps``; by default the task's whole episode: 500 steps,
5 s at 100 Hz, for Hover, 1000 for the others).

Then the learnt policy (the Gaussian's mean) flies ``--eval-episodes`` fresh
starts, against the hover action alone on the same starts, and once more from
the start of seed ``--replay-seed``. That flight's physical actions (thrust in
N and body rates in rad/s, one row per 10 ms period) become an open-loop
scenario file, which ``quadsim run`` flies through its ordinary outputs; the
largest distance between the replayed positions and the environment's is
printed (without wind the two are the same flight: 0 m).

Run from the repository::

    PYTHONPATH=src python examples/train_policy.py [--task Hover] [--generations 60]
        [--population 128] [--episodes 8] [--seed 0] [--out out/train_hover]
    PYTHONPATH=src python examples/train_policy.py --quick    # 20 short generations, ~6 s
    PYTHONPATH=src python examples/train_policy.py --task Waypoints

With the defaults it took 58 s on one core of a shared two-core machine (54 s of
training, 1024 vehicles per generation) and reached a mean return of 433 of 500
on 64 unseen starts, against 47 for the hover action alone (docs/rl.md). The
first run of a fresh numba cache compiles for about a minute more.

It writes into ``--out``:

* ``learning_curve.png``: the mean and best return of each generation and the
  return of the Gaussian's mean;
* ``policy.npz``: the learnt parameters ``theta`` (the Gaussian's last mean), its
  spread ``std``, ``hidden``, ``hover_action`` and the returns of each generation
  (:func:`load_policy` reads it);
* ``policy_flight.toml``: the replay as an open-loop scenario (``controller.type
  = "none"``, ``[open_loop] kind = "thrust_rates"``);
* ``flight/``: what ``quadsim run policy_flight.toml --out flight`` writes
  (``trajectory.csv``, ``responses.png``, ``run.json``), on which
  ``quadsim animate`` and ``quadsim report`` work.

The environments step on ``--threads`` numba threads (their ``threads`` keyword,
default 1 here): on a two-core machine with another job running, a step on two
threads waited for the busy core at every period (3 to 9 s per 500 steps of 256
vehicles, against 0.2 s on one thread).
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

TASK = "Hover"
VEHICLE = "crazyflie2"
ACTION_MODE = "thrust_rates"
#: Entries of the policy's input (see :func:`features`).
N_FEATURES = 11
#: Where each generation's seeds are drawn from; the evaluation's start above it, so the
#: policy is judged on starts it never trained on.
TRAIN_SEEDS = 2**30
EVAL_SEED = 2**30 + 1
#: Observation slices (quadsim.envs.observe, attitude "matrix").
_POSITION, _VELOCITY, _ROTATION, _RATES = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 18)


def features(obs: np.ndarray) -> np.ndarray:
    """The policy's input: (N, 22) observations (attitude "matrix") -> (N, 11) features.

    Position error (m) and velocity error (m/s) in the body frame, the Earth's z
    axis in body x and y (the tilt: 0 when level), and the body rates p, q, r
    (rad/s). Turning the errors into the body frame takes out the heading,
    which a linear map of the Earth-frame errors could not.
    """
    obs = np.asarray(obs, dtype=float)
    rotation = obs[:, _ROTATION].reshape(-1, 3, 3)  # body -> Earth, row by row
    # R^T e: the rows of R are the Earth axes in body coordinates.
    position = np.einsum("nij,ni->nj", rotation, obs[:, _POSITION])
    velocity = np.einsum("nij,ni->nj", rotation, obs[:, _VELOCITY])
    return np.concatenate([position, velocity, rotation[:, 2, :2], obs[:, _RATES]], axis=1)


def parameter_count(hidden: int) -> int:
    """Parameters of the policy with ``hidden`` tanh units (0: linear)."""
    if hidden == 0:
        return (N_FEATURES + 1) * 4
    return (N_FEATURES + 1) * hidden + (hidden + 1) * 4


def policy_actions(theta: np.ndarray, feats: np.ndarray, hidden: int, hover: np.ndarray):
    """Normalised actions of P policies, each on its own E vehicles.

    Parameters
    ----------
    theta : numpy.ndarray
        (P, :func:`parameter_count`) parameters, one row per policy.
    feats : numpy.ndarray
        (P, E, 11) features (:func:`features`) of each policy's vehicles.
    hidden : int
        Tanh units of the hidden layer; 0 for the linear policy.
    hover : numpy.ndarray
        (4,) the hover action (normalised), which the policy's output is added to.

    Returns
    -------
    numpy.ndarray
        (P, E, 4) actions in [-1, 1].
    """
    p = theta.shape[0]
    if hidden == 0:
        weights = theta[:, : N_FEATURES * 4].reshape(p, N_FEATURES, 4)
        out = np.einsum("pef,pfa->pea", feats, weights) + theta[:, None, N_FEATURES * 4 :]
    else:
        n1 = N_FEATURES * hidden
        w1 = theta[:, :n1].reshape(p, N_FEATURES, hidden)
        b1 = theta[:, n1 : n1 + hidden]
        w2 = theta[:, n1 + hidden : n1 + hidden + hidden * 4].reshape(p, hidden, 4)
        b2 = theta[:, n1 + hidden + hidden * 4 :]
        layer = np.tanh(np.einsum("pef,pfh->peh", feats, w1) + b1[:, None, :])
        out = np.einsum("peh,pha->pea", layer, w2) + b2[:, None, :]
    return np.clip(hover + np.tanh(out), -1.0, 1.0)


def env_id(task: str) -> str:
    """The Gymnasium id of ``task`` (``quadsim/<task>-v<version>``)."""
    from quadsim.envs.tasks import TASKS

    return TASKS[task].id


def make_envs(num_envs: int, steps: int | None, threads: int | None = 1, task: str = TASK):
    """The vector environment of ``task`` for ``num_envs`` crazyflie2 vehicles in
    thrust_rates, stepped on ``threads`` numba threads (None: all)."""
    import gymnasium

    import quadsim.envs  # noqa: F401  (registers the environments)

    keywords = {"vehicle": VEHICLE, "action_mode": ACTION_MODE, "attitude": "matrix",
                "threads": threads}  # fmt: skip
    if steps is not None:
        keywords["max_episode_steps"] = steps
    return gymnasium.make_vec(
        env_id(task), num_envs=num_envs, vectorization_mode="vector_entry_point", **keywords
    )


def evaluate(envs, theta: np.ndarray, seeds: np.ndarray, hidden: int) -> np.ndarray:
    """The first-episode return of each policy from each start.

    Parameters
    ----------
    envs : QuadsimVectorEnv
        A vector environment of ``P * E`` vehicles: vehicle ``p * E + e`` flies
        policy p from the start of seed ``seeds[e]``.
    theta : numpy.ndarray
        (P, n) parameters.
    seeds : numpy.ndarray
        (E,) the starts' seeds, the same for every policy.
    hidden : int
        See :func:`policy_actions`.

    Returns
    -------
    numpy.ndarray
        (P, E) returns: the rewards summed until each vehicle's first
        termination or truncation; what its autoreset starts after is not counted.
    """
    p, e = theta.shape[0], len(seeds)
    if envs.num_envs != p * e:
        raise ValueError(f"the vector env has {envs.num_envs} vehicles, not {p} x {e}")
    obs, _ = envs.reset(seed=[int(s) for _ in range(p) for s in seeds])
    hover = np.asarray(envs.hover_action, dtype=float)
    returns = np.zeros(p * e)
    running = np.ones(p * e, dtype=bool)
    while running.any():
        actions = policy_actions(theta, features(obs).reshape(p, e, -1), hidden, hover)
        obs, reward, terminated, truncated, _ = envs.step(actions.reshape(p * e, 4))
        returns += np.where(running, reward, 0.0)
        running &= ~(terminated | truncated)
    return returns.reshape(p, e)


@dataclass
class Generation:
    """One generation's figures: returns (summed rewards) and the Gaussian's spread."""

    mean: float  #: mean return over the population
    best: float  #: best candidate's mean return
    policy: float  #: the return of the Gaussian's mean (candidate 0)
    elite: float  #: mean return of the elites
    spread: float  #: mean standard deviation of the Gaussian after the refit
    seconds: float  #: wall time of the generation (s)


@dataclass
class Training:
    """The outcome of :func:`train`."""

    theta: np.ndarray  #: the Gaussian's last mean: the learnt parameters
    std: np.ndarray  #: its last standard deviations
    hidden: int
    hover_action: np.ndarray
    history: list[Generation] = field(default_factory=list)
    seconds: float = 0.0  #: wall time (s), the vector env's construction included


def train(generations: int = 60, population: int = 128, episodes: int = 8, *, seed: int = 0,
          elite: float = 0.2, hidden: int = 0, init_std: float = 0.2, extra_std: float = 0.1,
          steps: int | None = None, threads: int | None = 1, task: str = TASK,
          progress=print) -> Training:  # fmt: skip
    """Learn the policy's parameters with the cross-entropy method.

    Parameters
    ----------
    generations, population, episodes : int
        Refits of the Gaussian, candidates per generation, episodes per candidate.
    seed : int
        Seeds the candidates' draws and the generations' starts.
    elite : float
        Fraction of the population the Gaussian is refitted to (at least 2 candidates).
    hidden : int
        Tanh units of the hidden layer (0: linear policy).
    init_std : float
        The Gaussian's first standard deviation, every parameter.
    extra_std : float
        Standard deviation added to the refit's, falling linearly to 0 at the last
        generation: without it the spread collapses onto the first elites.
    steps : int, optional
        ``max_episode_steps`` of the environment (default the task's episode).
    threads : int, optional
        numba threads of the environment (None: all).
    task : str
        The task (:data:`quadsim.envs.tasks.TASKS`).
    progress : callable, optional
        Called with one line per generation; None for silence.

    Returns
    -------
    Training
    """
    if generations < 1 or population < 2 or episodes < 1:
        raise ValueError("generations, population and episodes must be >= 1, 2 and 1")
    start = time.perf_counter()
    rng = np.random.default_rng(seed)
    n_elite = max(2, round(elite * population))
    envs = make_envs(population * episodes, steps, threads, task)
    try:
        mean = np.zeros(parameter_count(hidden))
        std = np.full(mean.size, init_std)
        out = Training(mean, std, hidden, np.asarray(envs.hover_action, dtype=float))
        for g in range(generations):
            tic = time.perf_counter()
            theta = mean + std * rng.standard_normal((population, mean.size))
            theta[0] = mean
            seeds = rng.integers(0, TRAIN_SEEDS, episodes)
            scores = evaluate(envs, theta, seeds, hidden).mean(axis=1)
            elites = theta[np.argsort(scores)[-n_elite:]]
            noise = extra_std * (1.0 - g / generations)
            mean = elites.mean(axis=0)
            std = np.sqrt(elites.var(axis=0) + noise**2)
            record = Generation(
                mean=float(scores.mean()), best=float(scores.max()), policy=float(scores[0]),
                elite=float(np.sort(scores)[-n_elite:].mean()), spread=float(std.mean()),
                seconds=time.perf_counter() - tic,
            )  # fmt: skip
            out.history.append(record)
            if progress is not None:
                progress(
                    f"generation {g + 1:3d}/{generations}: return mean {record.mean:6.1f}, "
                    f"best {record.best:6.1f}, policy {record.policy:6.1f}, elite "
                    f"{record.elite:6.1f}; spread {record.spread:.3f}; {record.seconds:.2f} s"
                )
    finally:
        envs.close()
    out.theta, out.std = mean, std
    out.seconds = time.perf_counter() - start
    return out


def compare_with_hover(theta: np.ndarray, hidden: int, episodes: int, steps: int | None,
                       threads: int | None = 1, task: str = TASK):  # fmt: skip
    """(the policy's, the hover action's) mean return over ``episodes`` unseen starts."""
    envs = make_envs(2 * episodes, steps, threads, task)
    try:
        candidates = np.stack([theta, np.zeros_like(theta)])
        # Zero parameters give tanh(0) = 0: the hover action alone.
        returns = evaluate(envs, candidates, EVAL_SEED + np.arange(episodes), hidden)
    finally:
        envs.close()
    return float(returns[0].mean()), float(returns[1].mean())


@dataclass
class Flight:
    """One episode of the policy in the environment."""

    start: np.ndarray  #: (12,) the start: position, velocity, roll pitch yaw, body rates
    physical: np.ndarray  #: (n, 4) each period's thrust (N) and body rates (rad/s)
    positions: np.ndarray  #: (n + 1, 3) positions at the start and after each period (m)
    reward: float  #: the episode's return
    period: float  #: s per step
    dt: float  #: the plant step (s)
    ended: str  #: "truncated" or "terminated"


def fly_policy(theta: np.ndarray, hidden: int, seed: int, steps: int | None,
               threads: int | None = 1, task: str = TASK) -> Flight:  # fmt: skip
    """Fly the policy for one episode from the start of ``seed`` (a vector env of one)."""
    envs = make_envs(1, steps, threads, task)
    try:
        obs, _ = envs.reset(seed=seed)
        fleet = envs.fleet
        # The start the vehicle was placed in, as the Euler-angle state the env drew
        # (the measurement of sample 0 is that state).
        start = fleet.measured[0].copy()
        hover = np.asarray(envs.hover_action, dtype=float)
        physical, positions, total = [], [fleet.x[0, :3].copy()], 0.0
        while True:
            action = policy_actions(theta[None], features(obs)[None], hidden, hover)[0]
            physical.append(fleet.physical(action)[0])
            obs, reward, terminated, truncated, _ = envs.step(action)
            total += float(reward[0])
            # After the last step the state is still the episode's: the autoreset
            # waits for the next step.
            positions.append(fleet.x[0, :3].copy())
            if terminated[0] or truncated[0]:
                break
        return Flight(start, np.array(physical), np.array(positions), total, fleet.period,
                      fleet.dt, "terminated" if terminated[0] else "truncated")  # fmt: skip
    finally:
        envs.close()


def _number(value: float) -> str:
    """A float as TOML: repr, which reads back to the same double."""
    return repr(float(value))


def _vector(values) -> str:
    return "[" + ", ".join(_number(v) for v in values) + "]"


def scenario_text(flight: Flight, description: str) -> str:
    """The open-loop scenario file that flies ``flight``'s actions from its start."""
    n = flight.physical.shape[0]
    rows = "\n".join(
        f"  [{_number(round(k * flight.period, 9))}, "
        + ", ".join(_number(v) for v in flight.physical[k])
        + "],"
        for k in range(n)
    )
    s = flight.start
    return f'''# Written by examples/train_policy.py: the learnt policy's actions, open loop.
name = "policy_flight"
description = "{description}"

[vehicle]
preset = "{VEHICLE}"

[simulation]
dt = {_number(flight.dt)}
duration = {_number(round(n * flight.period, 9))}
attitude = "quaternion"

[controller]
type = "none"
rate = {_number(1.0 / flight.period)}

[open_loop]
kind = "{ACTION_MODE}"
# t (s), thrust U1 (N), body rates p, q, r (rad/s): each row held until the next.
table = [
{rows}
]

[initial]
position = {_vector(s[0:3])}
velocity = {_vector(s[3:6])}
euler = {_vector(s[6:9])}
body_rates = {_vector(s[9:12])}
'''


@contextlib.contextmanager
def _replacing(path: Path, mode: str = "w"):
    """A temporary file beside ``path``, renamed onto it when the block succeeds."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        # mkstemp makes the file private (0600); give it the mode open() would have.
        umask = os.umask(0o022)
        os.umask(umask)
        os.fchmod(fd, 0o666 & ~umask)
        with os.fdopen(fd, mode) as handle:
            yield handle
        os.replace(name, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(name)
        raise


def write_policy(path: Path, training: Training) -> None:
    """``policy.npz``: the parameters, the Gaussian, the history (:func:`load_policy` reads it)."""
    history = training.history
    with _replacing(path, "wb") as handle:
        np.savez(
            handle, theta=training.theta, std=training.std, hidden=training.hidden,
            hover_action=training.hover_action, n_features=N_FEATURES,
            mean_return=[g.mean for g in history], best_return=[g.best for g in history],
            policy_return=[g.policy for g in history],
        )  # fmt: skip


def load_policy(path):
    """The policy of a ``policy.npz``: a function of one observation (22,) -> action (4,)."""
    with np.load(path) as data:
        theta, hidden, hover = data["theta"], int(data["hidden"]), data["hover_action"]

    def act(obs):
        feats = features(np.asarray(obs, dtype=float)[None])[None]
        return policy_actions(theta[None], feats, hidden, hover)[0, 0].astype(np.float32)

    return act


def write_learning_curve(path: Path, training: Training, steps: int, hover: float | None,
                         task: str = TASK):  # fmt: skip
    """``learning_curve.png``: the returns of each generation (matplotlib, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    history = training.history
    generation = np.arange(1, len(history) + 1)
    figure, axes = plt.subplots(figsize=(6.4, 3.6), dpi=100)
    axes.plot(generation, [g.best for g in history], label="best candidate")
    axes.plot(generation, [g.policy for g in history], label="the Gaussian's mean")
    axes.plot(generation, [g.mean for g in history], label="population mean")
    if hover is not None:
        axes.axhline(hover, color="grey", linestyle=":", label="hover action alone")
    axes.set_xlabel("generation")
    axes.set_ylabel(f"return (at most {steps})")
    axes.set_ylim(0.0, steps * 1.02)
    axes.set_title(f"{env_id(task)}, {VEHICLE}, {ACTION_MODE}: cross-entropy method",
                   fontsize=10)  # fmt: skip
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right", fontsize=8)
    figure.tight_layout()
    with _replacing(path, "wb") as handle:
        figure.savefig(handle, format="png")
    plt.close(figure)


def trajectory_positions(path: Path) -> np.ndarray:
    """(samples, 4) t (s), x, y, z (m) of a ``trajectory.csv``."""
    with open(path, newline="") as handle:
        header = next(csv.reader(handle))
    columns = [header.index(name) for name in ("t", "x", "y", "z")]
    return np.loadtxt(path, delimiter=",", skiprows=1, usecols=columns, ndmin=2)


@dataclass
class Replay:
    """The scenario file's flight against the environment's."""

    status: int  #: exit status of ``quadsim run`` (0 flown to the end, 1 stopped early)
    max_difference: float  #: largest distance between the positions (m)
    final_difference: float  #: distance between the last positions (m)
    duration: float  #: how long the file's flight flew (s)


def replay(flight: Flight, scenario: Path, out_dir: Path) -> Replay:
    """Fly ``scenario`` with ``quadsim run`` into ``out_dir``; compare with ``flight``.

    The positions are compared at the start of every period the file's flight
    reached. A flight that stopped (a touchdown) ends within its last period, on
    the state the environment's vehicle stopped in and kept: those two are
    compared as well.
    """
    from quadsim.cli import main as quadsim

    status = quadsim(["run", str(scenario), "--out", str(out_dir)])
    if status not in (0, 1):
        raise RuntimeError(f"quadsim run {scenario} refused the file (exit status {status})")
    data = trajectory_positions(out_dir / "trajectory.csv")
    substeps = round(flight.period / flight.dt)
    rows = np.arange(0, data.shape[0], substeps)
    distance = np.linalg.norm(data[rows, 1:] - flight.positions[: rows.size], axis=1)
    last = float(np.linalg.norm(data[-1, 1:] - flight.positions[-1]))
    return Replay(status, max(float(distance.max()), last), last, float(data[-1, 0]))


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Learn a policy for a quadsim task (cross-entropy method), then "
        "replay it as an open-loop scenario file.",
    )
    from quadsim.envs.tasks import TASKS

    parser.add_argument("--task", choices=tuple(TASKS), default=TASK,
                        help="the environment's task (default %(default)s)")  # fmt: skip
    parser.add_argument("--generations", type=int, default=60, help="default %(default)s")
    parser.add_argument("--population", type=int, default=128, help="default %(default)s")
    parser.add_argument(
        "--episodes", type=int, default=8, help="episodes per candidate (default %(default)s)"
    )
    parser.add_argument("--seed", type=int, default=0, help="default %(default)s")
    parser.add_argument(
        "--elite", type=float, default=0.2, help="elite fraction (default %(default)s)"
    )
    parser.add_argument(
        "--init-std", type=float, default=0.2,
        help="first standard deviation of every parameter (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--hidden", type=int, default=0, help="tanh units of a hidden layer; 0: linear (default)"
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="max_episode_steps (default the task's episode: 500 for Hover, 1000 otherwise)",
    )
    parser.add_argument(
        "--eval-episodes", type=int, default=64,
        help="unseen starts the learnt policy is judged on (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--replay-seed", type=int, default=EVAL_SEED,
        help="seed of the replayed flight's start (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--threads", type=int, default=1,
        help="numba threads of the environments (default %(default)s)",
    )  # fmt: skip
    parser.add_argument(
        "--quick", action="store_true",
        help="20 generations of 64 candidates x 2 episodes of 200 steps (a smoke run)",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, default=None, metavar="DIR",
                        help="output folder (default out/train_<task>, lower case)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.out is None:
        args.out = Path(f"out/train_{args.task.lower()}")
    if args.quick:
        args.generations, args.population, args.episodes = 20, 64, 2
        args.steps = 200 if args.steps is None else args.steps
        args.eval_episodes = 16
    return args


@dataclass
class Summary:
    """What :func:`run` measured and wrote."""

    training: Training
    policy_return: float  #: mean return of the learnt policy on the unseen starts
    hover_return: float  #: the hover action's, same starts
    flight: Flight
    replay: Replay
    files: list[Path]


def run(args: argparse.Namespace) -> Summary:
    """Train, judge, write and replay (see the module docstring)."""
    start = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from quadsim.envs.tasks import TASKS

    task = args.task
    # The environments' own default: the task's duration at 100 Hz.
    steps = args.steps if args.steps is not None else round(TASKS[task].duration * 100)
    training = train(
        args.generations, args.population, args.episodes, seed=args.seed, elite=args.elite,
        hidden=args.hidden, init_std=args.init_std, steps=args.steps, threads=args.threads,
        task=task,
    )  # fmt: skip
    print(f"training: {training.seconds:.1f} s for {len(training.history)} generations of "
          f"{args.population} x {args.episodes} episodes")  # fmt: skip
    policy_return, hover_return = compare_with_hover(
        training.theta, training.hidden, args.eval_episodes, args.steps, args.threads, task
    )
    print(f"learnt policy: mean return {policy_return:.1f} of {steps} over {args.eval_episodes} "
          f"unseen starts; the hover action alone {hover_return:.1f}")  # fmt: skip
    policy_path, curve_path = out / "policy.npz", out / "learning_curve.png"
    write_policy(policy_path, training)
    write_learning_curve(curve_path, training, steps, hover_return, task)
    flight = fly_policy(training.theta, training.hidden, args.replay_seed, args.steps,
                        args.threads, task)  # fmt: skip
    print(f"replay start (seed {args.replay_seed}): position {np.round(flight.start[:3], 3)} m, "
          f"velocity {np.round(flight.start[3:6], 3)} m/s, euler {np.round(flight.start[6:9], 3)}"
          f" rad, body rates {np.round(flight.start[9:], 3)} rad/s; return {flight.reward:.1f} "
          f"({flight.ended} after {flight.physical.shape[0]} steps)")  # fmt: skip
    scenario = out / "policy_flight.toml"
    description = (f"open-loop replay of the {task} policy learnt by examples/train_policy.py "
                   f"(seed {args.seed}), from the start of seed {args.replay_seed}")  # fmt: skip
    with _replacing(scenario) as handle:
        handle.write(scenario_text(flight, description))
    replayed = replay(flight, scenario, out / "flight")
    print(f"replay: quadsim run flew {replayed.duration:g} s (exit status {replayed.status}); "
          f"largest position difference from the environment's rollout "
          f"{replayed.max_difference:.3g} m, at the end "
          f"{replayed.final_difference:.3g} m")  # fmt: skip
    files = [policy_path, curve_path, scenario, out / "flight"]
    print(f"wrote {', '.join(str(f) for f in files)}; see the flight with "
          f"`quadsim animate {out / 'flight'}` and `quadsim report {out / 'flight'}`")  # fmt: skip
    print(f"total: {time.perf_counter() - start:.1f} s")
    return Summary(training, policy_return, hover_return, flight, replayed, files)


def main(argv=None) -> int:
    run(parse_args(argv))
    return 0


if __name__ == "__main__":
    sys.exit(main())
