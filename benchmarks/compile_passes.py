"""Where an environment's first reset and step spend their compile: numba's passes, by name.

numba broadcasts an event around every compiler pass it runs (``numba:run_pass``, with the
pass's name and the function it compiles). A listener here sums each pass's own time (less
the passes of the functions it compiled inside it, such as a callee typed while its caller
is typed) by pass and by function, for the first ``reset`` and the first ``step`` of a
quadsim/Hover-v0 vector env. The native lowering passes include LLVM's optimisation and
machine code of the function's library; ``native_parfor_lowering`` of a parallel kernel
includes linking, optimising and emitting again all that its loop body calls, in the kernel's
library and its gufunc's wrappers.

Run it on an empty cache, or it measures loads (docs/architecture.md, "Keeping compiles
short"):

    QUADSIM_CACHE_DIR=$(mktemp -d) python benchmarks/compile_passes.py [--observation imu]
"""

from __future__ import annotations

import argparse
import collections
import time

import numpy as np
from numba.core import event

try:
    import gymnasium
except ImportError:  # pragma: no cover - a one-line message for the missing extra
    raise SystemExit("compile_passes needs the rl extra: pip install 'quadsim[rl]'") from None

import quadsim.envs  # noqa: F401  (registers the tasks)


class PassTimes(event.Listener):
    """Own seconds of each compiler pass, by pass name and by compiled function."""

    def __init__(self):
        self._open: list[list[float]] = []  # [start, seconds of the passes nested in it]
        self.by_pass: collections.Counter = collections.Counter()
        self.by_function: collections.Counter = collections.Counter()

    def on_start(self, ev):
        self._open.append([time.perf_counter(), 0.0])

    def on_end(self, ev):
        start, nested = self._open.pop()
        seconds = time.perf_counter() - start
        if self._open:
            self._open[-1][1] += seconds
        name = ev.data["name"].split(" [")[0]
        function = ev.data["qualname"].rsplit(".", 1)[-1]
        self.by_pass[name] += seconds - nested
        self.by_function[function] += seconds - nested

    def report(self, title: str, seconds: float, top: int) -> None:
        print(f"{title}: {seconds:.1f} s")
        for label, counter in (("pass", self.by_pass), ("function", self.by_function)):
            print(f"  by {label} (own seconds):")
            for key, value in counter.most_common(top):
                print(f"    {value:7.2f}  {key}")
        self.by_pass.clear()
        self.by_function.clear()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--observation", choices=["truth", "imu", "estimate"], default="truth")
    parser.add_argument("--precision", choices=["float32", "float64"], default="float64")
    parser.add_argument("--top", type=int, default=12)
    args = parser.parse_args()
    keywords = {"observation": args.observation, "precision": args.precision}
    if args.observation != "truth":  # an IMU and a motion capture, as tests/test_env_observation
        keywords["scenario"] = {"sensors": {"imu": {"rate": 100.0},
                                            "mocap": {"rate": 100.0, "position_noise": 0.002,
                                                      "attitude_noise": 0.005}}}  # fmt: skip
    times = PassTimes()
    event.register("numba:run_pass", times)
    envs = gymnasium.make_vec("quadsim/Hover-v0", num_envs=8,
                              vectorization_mode="vector_entry_point", **keywords)  # fmt: skip
    times.by_pass.clear()
    times.by_function.clear()
    start = time.perf_counter()
    envs.reset(seed=0)
    times.report("first reset", time.perf_counter() - start, args.top)
    actions = np.zeros(envs.action_space.shape, dtype=envs.action_space.dtype)
    start = time.perf_counter()
    envs.step(actions)
    times.report("first step", time.perf_counter() - start, args.top)


if __name__ == "__main__":
    main()
