"""Compile ahead of time the loop variants the examples use: ``quadsim warmup``.

numba compiles one variant of the time loop for each body and for "anything
beyond the seed's model" or not (:func:`quadsim.engine.kernels.switch_tag`), and
one of the vectorised batch per integrator, the first time a flight needs it,
and caches it (:mod:`quadsim._jit.cache`). :func:`warmup` flies a few samples
of one small scenario per variant, so that a user's first real run of any
example loads its machine code instead of compiling it.

Each variant is a scenario document, loaded by the same loader as a file
(:func:`quadsim.io.scenario_file.run_spec_from_dict`), so that it compiles
exactly what a file of that kind flies. ``tests/test_warmup.py`` checks that
the variants cover every file in ``scenarios/`` and ``sweeps/``. The Gymnasium
environments' step is one more (:data:`ENVIRONMENT_VARIANTS`, with the ``rl`` extra).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

from quadsim.io.scenario_file import RunSpec, run_spec_from_dict

#: A few samples: enough to compile and run every branch's code once.
_SHORT = {"duration": 0.004, "dt": 0.001}
_STEP = {"step_time": 0.001, "z": 1.0}
_DRAG = {"linear_drag": [0.1, 0.1, 0.1]}


@dataclass(frozen=True)
class Variant:
    """One compiled variant: a name, a scenario document and whether it flies as a batch.

    Attributes
    ----------
    name : str
        Short label, printed by ``quadsim warmup``.
    document : dict
        The scenario file's tables, as :func:`tomllib.loads` would give them.
    batch : bool
        Fly it through :func:`quadsim.sim.batch.fly_batch` (the loops sweeps use)
        instead of :func:`quadsim.simulate`.
    """

    name: str
    document: dict
    batch: bool = False

    def run_spec(self) -> RunSpec:
        """The checked flight of :attr:`document`."""
        return run_spec_from_dict(self.document, source=f"<warmup {self.name}>", name=self.name)

    def warm(self) -> None:
        """Fly it: compile (or load) its loop."""
        from quadsim.sim.batch import fly_batch

        spec = self.run_spec()
        if self.batch:
            fly_batch([spec])
        else:
            spec.simulate()


@dataclass(frozen=True)
class EnvironmentVariant:
    """The compiled step of a Gymnasium environment (the ``rl`` extra): made as a vector
    environment of two, reset and stepped once, which compiles the fleet's step and its
    observation for every task of that action and observation mode.

    Attributes
    ----------
    name : str
        Short label, printed by ``quadsim warmup``.
    environment : str
        The Gymnasium id (``quadsim/Hover-v0``).
    keywords : dict
        The environment's keywords beyond its defaults.
    """

    name: str
    environment: str
    keywords: dict = field(default_factory=dict)

    def warm(self) -> None:
        """Make, reset and step it once."""
        gymnasium = environments_module()
        envs = gymnasium.make_vec(self.environment, num_envs=2, **self.keywords)
        try:
            envs.reset(seed=0)
            envs.step(envs.action_space.sample())
        finally:
            envs.close()


def environments_module():
    """Gymnasium with quadsim's environments registered.

    Raises
    ------
    ValueError
        Without Gymnasium, in one line: what to install.
    """
    try:
        import gymnasium
    except ImportError:
        raise ValueError(
            "warming up the environments needs Gymnasium: pip install 'quadsim[rl]'"
        ) from None
    import quadsim.envs  # noqa: F401 - registers quadsim/Hover-v0 and the other tasks

    return gymnasium


def environments_available() -> bool:
    """Whether Gymnasium (the ``rl`` extra) is installed."""
    import importlib.util

    return importlib.util.find_spec("gymnasium") is not None


_SEED = {"simulation": _SHORT, "setpoints": _STEP}
_QUATERNION = {"simulation": {**_SHORT, "attitude": "quaternion"}, "setpoints": _STEP}


#: Onboard sensors, and the estimator that flies on them: the loop of its own that samples them.
_SENSING = {
    **_SEED,
    "sensors": {"imu": {"rate": 1000.0}, "mocap": {"rate": 1000.0}},
    "estimator": {"type": "eskf"},
}


def _with_drag(document: dict) -> dict:
    """The document with linear drag on: the loop variant of every option beyond the seed's."""
    return {**document, "aerodynamics": _DRAG}


#: The variants of ``quadsim reproduce``, ``scenarios/seed.toml`` and sweeps of the seed's model.
DEFAULT_VARIANTS = (
    Variant("seed", _SEED),
    Variant("seed-batch", _SEED, batch=True),
)
#: Every variant the examples in ``scenarios/`` and ``sweeps/`` use. The loops read the
#: controller and the integrator at run time, so one flight of each compiles the loop
#: for every controller and integrator of its body and model.
ALL_VARIANTS = DEFAULT_VARIANTS + (
    Variant("any-option", _with_drag(_SEED)),
    Variant("any-option-batch", _with_drag(_SEED), batch=True),
    Variant("quaternion", _QUATERNION),
    Variant("sensors", _SENSING),
    Variant("sensors-batch", _SENSING, batch=True),
)


#: The environments' steps: the three tasks share one (``thrust_rates``, observing the truth,
#: their defaults); a cold ``gymnasium.make_vec`` of any of them compiles it (43.7 s measured by
#: ``benchmarks/bench_compile.py --only envs`` on a 2-core host).
ENVIRONMENT_VARIANTS = (EnvironmentVariant("envs", "quadsim/Hover-v0"),)


def warmup(variants=DEFAULT_VARIANTS, report: Callable | None = None) -> float:
    """Fly each variant briefly, compiling (or loading) its machine code; return the seconds.

    Parameters
    ----------
    variants : sequence of Variant or EnvironmentVariant
        Default :data:`DEFAULT_VARIANTS`; :data:`ALL_VARIANTS` for every example, and
        :data:`ENVIRONMENT_VARIANTS` for the environments.
    report : callable, optional
        Called as ``report(variant, seconds)`` after each variant.
    """
    start = time.perf_counter()
    for variant in variants:
        began = time.perf_counter()
        variant.warm()
        if report is not None:
            report(variant, time.perf_counter() - began)
    return time.perf_counter() - start
