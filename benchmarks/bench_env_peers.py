"""Environment steps per second of quadsim's vector env beside its peers', in the same run.

One row per N (vehicles stepped together) and one column per simulator, each the median
env-steps per second (one vehicle advanced by one env step) of ``--repeats`` runs of
``--steps`` steps, after an untimed run that compiles:

* ``quadsim``: ``quadsim/Hover-v0`` as ``bench_envs.py`` steps it (100 Hz control, 10
  plant steps of 1 ms, explicit Euler on the quaternion body, rotors with their lag, drag, the
  ground; observation, reward, terminations and autoreset computed), measured in this
  process before and after the peers (the median of both);
* ``crazyflow Sim``: crazyflow's batched ``Sim`` (JAX on the CPU, float32):
  first-principles dynamics (explicit Euler), its body-rate controller at 100 Hz
  (collective thrust and body rates, the ``thrust_rates`` action's inputs), 10 steps of
  1 ms per env step. It computes no observation, reward, termination or reset: the
  figure is its physics and control alone;
* ``crazyflow env``: its Gymnasium vector env ``DroneReachPos-v0`` at 100 Hz (its
  physics stays at 500 Hz: 5 steps per env step; attitude actions), as shipped;
* ``PyFlyt``: ``PyFlyt/QuadX-Hover-v4`` (PyBullet) in flight mode 0 (body rates and
  thrust) at 120 Hz, the nearest rate its environment allows to 100 Hz (a divisor of 120;
  its physics at 240 Hz: 2 steps per env step), one PyBullet client per environment,
  stepped N at a time by Gymnasium's ``SyncVectorEnv``. N is capped where the clients
  would not fit in half of the memory available (measured per client).

The peers do not depend on quadsim, nor quadsim on them, and they need packages that
cannot share one environment (crazyflow 0.4 needs NumPy 2, PyFlyt 0.29 NumPy 1): each is
measured in a child process of the Python given by ``--crazyflow-python`` and
``--pyflyt-python`` (default: this one); a peer that is not installed there is reported
as such, in one line. To install them (not test dependencies; about 1 GB)::

    python3 -m venv /tmp/cf && /tmp/cf/bin/pip install crazyflow==0.4.0
    python3 -m venv /tmp/pf && /tmp/pf/bin/pip install PyFlyt==0.29.0
    PYTHONPATH=src python benchmarks/bench_env_peers.py \\
        --crazyflow-python /tmp/cf/bin/python --pyflyt-python /tmp/pf/bin/python

Usage::

    python benchmarks/bench_env_peers.py [--sizes 1 64 4096] [--steps S] [--repeats R]
        [--crazyflow-python PY] [--pyflyt-python PY]

Prints figures; asserts nothing. The issue's target: quadsim above every peer at every N.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

#: Seconds a child may take (its compile included) before it is reported as too slow.
CHILD_TIMEOUT = 900
#: The peers: column title, the module the child needs.
PEERS = {"crazyflow-sim": ("crazyflow Sim", "crazyflow"),
         "crazyflow-env": ("crazyflow env", "crazyflow"),
         "pyflyt": ("PyFlyt", "PyFlyt")}  # fmt: skip


def _median_rate(step, n: int, steps: int, repeats: int, reset) -> float:
    """Median env-steps per second of ``steps`` calls of ``step(k)``, after one untimed run."""
    reset()
    for k in range(min(steps, 5)):
        step(k)
    rates = []
    for _ in range(repeats):
        reset()
        start = time.perf_counter()
        for k in range(steps):
            step(k)
        rates.append(n * steps / (time.perf_counter() - start))
    return statistics.median(rates)


def _actions(n: int, steps: int, hover: np.ndarray, spread: np.ndarray) -> np.ndarray:
    """``steps`` batches of float32 actions: ``hover`` plus uniform noise of +- ``spread``."""
    rng = np.random.default_rng(0)
    return (hover + rng.uniform(-1.0, 1.0, (steps, n, 4)) * spread).astype(np.float32)


def crazyflow_sim(n: int, steps: int, repeats: int) -> dict:
    """crazyflow's ``Sim``: body-rate control at 100 Hz, 10 dynamics steps of 1 ms."""
    import jax.numpy as jnp
    from crazyflow.sim import Sim

    sim = Sim(n_worlds=n, n_drones=1, dynamics="first_principles", control="body_rate",
              freq=1000, body_rate_freq=100, device="cpu")  # fmt: skip
    weight = float(np.asarray(sim.data.params.mass).ravel()[0]) * 9.81
    # Its command is [wx, wy, wz, collective thrust (N)].
    actions = _actions(n, steps, np.array([0.0, 0.0, 0.0, weight]),
                       np.array([0.5, 0.5, 0.5, 0.1 * weight]))[:, :, None, :]  # fmt: skip

    def step(k: int) -> None:
        sim.body_rate_control(jnp.asarray(actions[k]))
        sim.step(10)
        sim.data.states.pos.block_until_ready()

    rate = _median_rate(step, n, steps, repeats, sim.reset)
    return {"rate": rate, "dtype": str(sim.data.states.pos.dtype)}


def crazyflow_env(n: int, steps: int, repeats: int) -> dict:
    """crazyflow's ``DroneReachPos-v0`` vector env at 100 Hz, as shipped."""
    import crazyflow.envs  # noqa: F401  (registers the ids)
    import gymnasium

    envs = gymnasium.make_vec("DroneReachPos-v0", num_envs=n, freq=100, device="cpu")
    space = envs.action_space
    low, high = np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float)
    actions = _actions(n, steps, (low + high) / 2, (high - low) / 20)

    def step(k: int) -> None:
        observation = envs.step(actions[k])[0]
        observation["pos"].block_until_ready()

    return {"rate": _median_rate(step, n, steps, repeats, lambda: envs.reset(seed=0))}


def _resident_bytes() -> int:
    """This process's resident memory (bytes), from /proc (Linux)."""
    pages = int(Path("/proc/self/statm").read_text().split()[1])
    return pages * 4096


def _available_bytes() -> int:
    for line in Path("/proc/meminfo").read_text().splitlines():
        if line.startswith("MemAvailable:"):
            return int(line.split()[1]) * 1024
    raise RuntimeError("no MemAvailable in /proc/meminfo")


def pyflyt(n: int, steps: int, repeats: int) -> dict:
    """PyFlyt's ``QuadX-Hover-v4``: mode 0 at 120 Hz, N environments in a SyncVectorEnv."""
    import gymnasium
    import PyFlyt.gym_envs  # noqa: F401  (registers the ids)

    def make():
        return gymnasium.make("PyFlyt/QuadX-Hover-v4", flight_mode=0, agent_hz=120)

    # The second client's memory: the first one's includes PyBullet's own start.
    probes = [make()]
    probes[0].reset(seed=0)
    before = _resident_bytes()
    probes.append(make())
    probes[1].reset(seed=0)
    per_client = max(_resident_bytes() - before, 1)
    for probe in probes:
        probe.close()
    if n * per_client > _available_bytes() / 2:
        return {"skip": f"{n} PyBullet clients of {per_client / 2**20:.0f} MB each would not "
                        "fit in half of the available memory"}  # fmt: skip
    envs = gymnasium.vector.SyncVectorEnv([make] * n)
    space = envs.single_action_space
    low, high = np.asarray(space.low, dtype=float), np.asarray(space.high, dtype=float)
    # Mode 0: body rates (rad/s) and a thrust in [0, 1]; around a thrust near hover.
    hover = np.where(np.arange(4) == 3, 0.5 * (low + high)[3] + 0.25 * (high - low)[3], 0.0)
    actions = _actions(n, steps, hover, (high - low) / 20)

    def step(k: int) -> None:
        envs.step(actions[k])

    rate = _median_rate(step, n, steps, repeats, lambda: envs.reset(seed=0))
    return {"rate": rate, "client_mb": per_client / 2**20}


CHILDREN = {"crazyflow-sim": crazyflow_sim, "crazyflow-env": crazyflow_env, "pyflyt": pyflyt}


def child_rate(python: str, peer: str, n: int, steps: int, repeats: int) -> dict:
    """Run one peer's measurement in a child process of ``python``; its JSON answer."""
    module = PEERS[peer][1]
    found = subprocess.run([python, "-c", f"import {module}"], capture_output=True, check=False)
    if found.returncode != 0:
        return {"skip": f"{module} is not installed for {python}"}
    # In a folder of its own, removed after: MuJoCo (crazyflow's) writes MUJOCO_LOG.TXT
    # into the working folder.
    try:
        with tempfile.TemporaryDirectory(prefix="bench_env_peers.") as folder:
            done = subprocess.run(
                [python, str(Path(__file__).resolve()), "--child", peer, "--sizes", str(n),
                 "--steps", str(steps), "--repeats", str(repeats)],
                capture_output=True, text=True, timeout=CHILD_TIMEOUT, check=False, cwd=folder,
            )  # fmt: skip
    except subprocess.TimeoutExpired:
        return {"skip": f"took more than {CHILD_TIMEOUT} s"}
    answers = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not answers:
        last = (done.stderr.strip().splitlines() or ["no output"])[-1]
        return {"skip": f"failed: {last[:160]}"}
    return json.loads(answers[-1])


def quadsim_rates(n: int, steps: int, repeats: int) -> list[float]:
    """quadsim's native vector env in float64 and in float32, as ``bench_envs.py`` measures
    them (in alternating rounds)."""
    # Imported here: a child measuring a peer runs where quadsim may not be installed.
    from bench_envs import native, rates_alternating

    both = [native(n, precision=precision) for precision in ("float64", "float32")]
    rates = rates_alternating(both, steps, repeats)
    for envs in both:
        envs.close()
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 64, 4096])
    parser.add_argument("--steps", type=int, default=200, help="env steps per timed run")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--crazyflow-python", default=sys.executable)
    parser.add_argument("--pyflyt-python", default=sys.executable)
    parser.add_argument("--child", choices=sorted(CHILDREN), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        # Inside a child: one peer at one N, one JSON line on stdout.
        print(json.dumps(CHILDREN[args.child](args.sizes[0], args.steps, args.repeats)))
        return
    pythons = {"crazyflow-sim": args.crazyflow_python, "crazyflow-env": args.crazyflow_python,
               "pyflyt": args.pyflyt_python}  # fmt: skip
    print(
        f"env-steps/s, median of {args.repeats} runs of {args.steps} steps; the peers in "
        "child processes (see the docstring for what each steps)"
    )
    titles = ["quadsim f64", "quadsim f32"] + [PEERS[peer][0] for peer in PEERS]
    print(f"{'N':>6}" + "".join(f"{title:>16}" for title in titles) + f"{'quadsim / best':>16}")
    notes = []
    for n in args.sizes:
        first = quadsim_rates(n, args.steps, args.repeats)
        answers = {peer: child_rate(pythons[peer], peer, n, args.steps, args.repeats)
                   for peer in PEERS}  # fmt: skip
        # Before and after the peers, so that a change of the machine's load shows in both.
        again = quadsim_rates(n, args.steps, args.repeats)
        wide, narrow = (statistics.median(pair) for pair in zip(first, again, strict=True))
        ours = min(wide, narrow)  # the slower precision, against the best peer
        cells = [f"{wide:>16.3g}", f"{narrow:>16.3g}"]
        for peer, answer in answers.items():
            cells.append(f"{answer['rate']:>16.3g}" if "rate" in answer else f"{'-':>16}")
            if "skip" in answer:
                notes.append(f"{PEERS[peer][0]} at N = {n}: {answer['skip']}")
        rates = [answer["rate"] for answer in answers.values() if "rate" in answer]
        ratio = f"{ours / max(rates):>16.1f}" if rates else f"{'-':>16}"
        print(f"{n:>6}" + "".join(cells) + ratio, flush=True)
    for note in notes:
        print(f"not measured: {note}")


if __name__ == "__main__":
    main()
