"""Gains that meet a step-response specification, found by simulating the flight.

:func:`tune` searches the gains of one channel of a scenario file's controller
for a specification such as ``"settling_time<=1.5,overshoot<=5"``: every
candidate is flown with :func:`quadsim.simulate` (the scenario's own vehicle,
manoeuvre, duration and model options) and measured with
:func:`quadsim.step_metrics` from the step time, exactly as ``quadsim run``
measures it. The search is scipy's differential evolution on the logarithms of
the gains, within bounds, with a fixed seed: the same call gives the same gains.

Which gains a controller has is listed once per controller
(:data:`TUNABLE_CONTROLLERS`, for the registry's records marked ``tunable``): a
name per gain and channel, its role (``p``, ``i`` or ``d``) and how to read and
write it in a :class:`RunSpec`. A controller with more gains, a PID with ``ki``,
is added by one more entry and its record's ``tunable``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from quadsim._util.files import json_number
from quadsim._util.validation import require_float
from quadsim.analysis.linearisation import SEED_PD_CHANNEL_GAINS, channel_loops
from quadsim.analysis.metrics import StepMetrics, step_metrics
from quadsim.control import registry
from quadsim.sim.run_spec import RunSpec
from quadsim.sim.scenario import CHANNEL_STATE_INDEX, CHANNELS

#: Metrics a target may name: every field of :class:`quadsim.analysis.metrics.StepMetrics`.
TARGET_METRICS = tuple(field.name for field in dataclasses.fields(StepMetrics))
#: Metrics that are never negative (times from the step in s, over/undershoot in %).
NONNEGATIVE_METRICS = ("rise_time", "settling_time", "peak_time", "overshoot", "undershoot")
#: Comparison operators of a target.
OPERATORS = ("<=", ">=")

#: Room wanted on each target, as a fraction of its scale (see :func:`tune`).
DEFAULT_MARGIN = 0.05
#: Each gain is searched within this factor either side of its value in the scenario.
DEFAULT_SPAN = 100.0
#: Simulations one tune may fly at most.
DEFAULT_MAX_EVALUATIONS = 2000
#: Seed of the search's random numbers.
DEFAULT_SEED = 0
#: Population per gain of the differential evolution.
_POPULATION = 15

# Normalised penalties of a metric that does not exist (e.g. a response that never
# settles) and of a flight that stops early: worse than any measured miss.
_UNDEFINED_PENALTY = 1e3
_FAILED_PENALTY = 1e6
# Smallest scale of a target, so that a target of 0 still normalises: s, %, signal units.
_TIME_FLOOR = 0.01
_PERCENT_FLOOR = 1.0
_LEVEL_FLOOR = 0.01
# Natural frequency (rad/s) and damping of the critically damped loop whose gains
# centre the search of a gain that is 0 in the scenario.
_ZERO_GAIN_WN = 1.0
_ZERO_GAIN_ZETA = 1.0

_TARGET_PATTERN = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*(<=|>=)\s*(\S+)\s*$")


@dataclass(frozen=True)
class Target:
    """One requirement on a step-response metric, e.g. ``settling_time <= 1.5``.

    Parameters
    ----------
    metric : str
        A field of :class:`quadsim.analysis.metrics.StepMetrics`: ``settling_time``,
        ``rise_time``, ``peak_time`` (s, from the step), ``overshoot``,
        ``undershoot`` (% of the step), ``peak``, ``settling_min``,
        ``settling_max``, ``steady_state`` (signal units: m or rad).
    operator : {"<=", ">="}
        Upper or lower bound.
    value : float
        The bound, in the metric's units.

    Raises
    ------
    ValueError
        For an unknown metric or operator, a non-finite value, or a bound no
        response can meet (a time or over/undershoot below 0).
    """

    metric: str
    operator: str
    value: float

    def __post_init__(self) -> None:
        if self.metric not in TARGET_METRICS:
            close = difflib.get_close_matches(str(self.metric), TARGET_METRICS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ValueError(
                f"target {self.text}: unknown metric {self.metric!r}{hint} "
                f"(metrics: {', '.join(TARGET_METRICS)})"
            )
        if self.operator not in OPERATORS:
            raise ValueError(f"target {self.text}: operator must be <= or >=")
        value = require_float(f"target {self.text}: value", self.value)
        if self.metric in NONNEGATIVE_METRICS and self.operator == "<=" and value < 0.0:
            raise ValueError(
                f"target {self.text}: {self.metric} is never negative, so it cannot be <= {value:g}"
            )
        object.__setattr__(self, "value", value)

    @property
    def text(self) -> str:
        """The target as written: ``metric<=value``."""
        value = self.value
        shown = f"{value:g}" if isinstance(value, int | float) else repr(value)
        return f"{self.metric}{self.operator}{shown}"

    def __str__(self) -> str:
        return self.text

    def slack(self, metrics: StepMetrics) -> float:
        """How far ``metrics`` is inside the bound (metric's units): < 0 missed, NaN undefined."""
        achieved = getattr(metrics, self.metric)
        return self.value - achieved if self.operator == "<=" else achieved - self.value

    def met(self, metrics: StepMetrics) -> bool:
        """True if ``metrics`` meets the bound (an undefined metric never does)."""
        return self.slack(metrics) >= 0.0


def _target_from_text(text: str) -> Target:
    match = _TARGET_PATTERN.match(text)
    if match is None:
        shown = text.strip()
        if not shown:
            raise ValueError("targets: empty target (a stray comma?)")
        if re.search(r"[<>=]", shown):
            raise ValueError(f"target {shown!r}: the comparison must be <= or >=")
        raise ValueError(f"target {shown!r}: expected METRIC<=VALUE or METRIC>=VALUE")
    metric, operator, number = match.groups()
    try:
        value = float(number)
    except ValueError:
        raise ValueError(f"target {text.strip()!r}: {number!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"target {text.strip()!r}: the value must be finite")
    return Target(metric, operator, value)


def parse_targets(targets: str | Mapping | Sequence[Target]) -> tuple[Target, ...]:
    """Read a specification into :class:`Target` objects, strictly.

    Parameters
    ----------
    targets : str, dict or sequence of Target
        ``"settling_time<=1.5,overshoot<=5"`` (comma-separated, each
        ``METRIC<=VALUE`` or ``METRIC>=VALUE``); or a dict metric -> bound,
        where a number is an upper bound and a pair ``(">=", 0.2)`` names the
        operator; or Targets.

    Returns
    -------
    tuple of Target

    Raises
    ------
    ValueError
        Naming the target: malformed text, an unknown metric, a non-finite or
        impossible bound, the same bound given twice, or a lower bound above
        the upper bound of the same metric.
    """
    if isinstance(targets, str):
        parsed = tuple(_target_from_text(item) for item in targets.split(","))
    elif isinstance(targets, Mapping):
        items = []
        for metric, bound in targets.items():
            if isinstance(bound, tuple | list) and len(bound) == 2:
                operator, value = bound
            else:
                operator, value = "<=", bound
            items.append(Target(metric, operator, value))
        parsed = tuple(items)
    elif isinstance(targets, Sequence) and all(isinstance(t, Target) for t in targets):
        parsed = tuple(targets)
    else:
        raise ValueError(f"targets must be a string, a dict or Targets, got {targets!r}")
    if not parsed:
        raise ValueError("targets: give at least one target, e.g. 'settling_time<=1.5'")
    seen = {}
    for target in parsed:
        key = (target.metric, target.operator)
        if key in seen:
            raise ValueError(f"target {target}: {target.metric}{target.operator} given twice")
        seen[key] = target.value
    for (metric, operator), value in seen.items():
        upper = seen.get((metric, "<="))
        if operator == ">=" and upper is not None and value > upper:
            raise ValueError(
                f"targets {metric}>={value:g} and {metric}<={upper:g} cannot both be met"
            )
    return parsed


# --- Controllers and their gains -------------------------------------------------------
@dataclass(frozen=True)
class TunableController:
    """The gains of one controller, per channel, and where they live in a RunSpec.

    Attributes
    ----------
    name : str
        The ``options.controller`` value it applies to.
    channel_gains : tuple of (channel, ((gain, role), ...))
        For each channel the gains tuned together; role ``"p"``, ``"i"`` or
        ``"d"`` (proportional, integral, derivative) sets the default search
        range of a gain that is 0 in the scenario.
    read : callable
        ``read(spec) -> dict`` of every gain of the controller by name.
    write : callable
        ``write(spec, gains) -> RunSpec`` with the given gains changed.
    """

    name: str
    channel_gains: tuple[tuple[str, tuple[tuple[str, str], ...]], ...]
    read: Callable[[RunSpec], Mapping[str, float]]
    write: Callable[[RunSpec, Mapping[str, float]], RunSpec]

    def gains(self, channel: str) -> tuple[tuple[str, str], ...]:
        """(gain, role) pairs of ``channel``."""
        return dict(self.channel_gains)[channel]


def _read_seed_pd(spec: RunSpec) -> dict[str, float]:
    return dataclasses.asdict(spec.preset.gains)


def _write_seed_pd(spec: RunSpec, gains: Mapping[str, float]) -> RunSpec:
    chosen = spec.preset
    tuned = dataclasses.replace(chosen, gains=dataclasses.replace(chosen.gains, **gains))
    return dataclasses.replace(spec, preset=tuned)


#: The PID's gains as tune names them: "<channel>_<kp|ki|kd>".
PID_GAIN_ROLES = (("kp", "p"), ("ki", "i"), ("kd", "d"))


def _read_pid(spec: RunSpec) -> dict[str, float]:
    pid = spec.options.pid
    return {
        f"{channel}_{gain}": getattr(getattr(pid, channel), gain)
        for channel in CHANNELS
        for gain, _ in PID_GAIN_ROLES
    }


def _write_pid(spec: RunSpec, gains: Mapping[str, float]) -> RunSpec:
    pid = spec.options.pid
    for name, value in gains.items():
        channel, gain = name.rsplit("_", 1)
        loop = dataclasses.replace(getattr(pid, channel), **{gain: value})
        pid = dataclasses.replace(pid, **{channel: loop})
    return dataclasses.replace(spec, options=dataclasses.replace(spec.options, pid=pid))


#: How :func:`tune` reads and writes each controller's gains, by controller name. The
#: seed's PD keeps its gains in ``preset.gains``, the PID in ``options.pid``.
_GAINS = {
    "seed-pd": TunableController(
        name="seed-pd",
        channel_gains=tuple(
            (channel, ((kp, "p"), (kd, "d"))) for channel, kp, kd in SEED_PD_CHANNEL_GAINS
        ),
        read=_read_seed_pd,
        write=_write_seed_pd,
    ),
    "pid": TunableController(
        name="pid",
        channel_gains=tuple(
            (channel, tuple((f"{channel}_{gain}", role) for gain, role in PID_GAIN_ROLES))
            for channel in CHANNELS
        ),
        read=_read_pid,
        write=_write_pid,
    ),
}
#: The controllers :func:`tune` knows: those whose record says ``tunable``
#: (:mod:`quadsim.control.registry`), in the registry's order.
TUNABLE_CONTROLLERS = tuple(_GAINS[r.name] for r in registry.BUILT_IN if r.tunable)


def tunable_controller(name: str) -> TunableController:
    """The :class:`TunableController` of ``options.controller == name``.

    Raises
    ------
    ValueError
        If the controller has no gains :func:`tune` knows (e.g. ``"none"``, open loop).
    """
    for controller in TUNABLE_CONTROLLERS:
        if controller.name == name:
            return controller
    if name == "none":
        raise ValueError("controller.type 'none' flies open loop: it has no gains to tune")
    known = ", ".join(repr(c.name) for c in TUNABLE_CONTROLLERS)
    raise ValueError(f"controller {name!r} has no tunable gains listed; tune knows {known}")


def stepped_channels(spec: RunSpec) -> tuple[str, ...]:
    """Channels whose setpoint steps in the scenario, in :data:`CHANNELS` order."""
    return tuple(
        channel
        for channel, amplitude in zip(CHANNELS, spec.scenario.amplitudes, strict=True)
        if amplitude != 0.0
    )


def select_channel(spec: RunSpec, channel: str | None) -> str:
    """The channel to tune: ``channel`` if given (it must be stepped), else the one stepped.

    Raises
    ------
    ValueError
        For an unknown channel, one the scenario does not step, no stepped
        channel, or several stepped and none chosen.
    """
    stepped = stepped_channels(spec)
    if channel is not None:
        if channel not in CHANNELS:
            raise ValueError(f"channel must be one of {', '.join(CHANNELS)}; got {channel!r}")
        if channel not in stepped:
            raise ValueError(
                f"channel {channel!r}: the scenario does not step it "
                f"(stepped: {', '.join(stepped) or 'none'})"
            )
        return channel
    if not stepped:
        raise ValueError("the scenario steps no channel: there is no step response to tune")
    if len(stepped) > 1:
        raise ValueError(
            f"the scenario steps {', '.join(stepped)}: choose the channel to tune "
            "(channel=..., --channel)"
        )
    return stepped[0]


# --- The search ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class TuneResult:
    """What :func:`tune` found.

    Attributes
    ----------
    channel : str
        The channel tuned.
    controller : str
        The controller whose gains were tuned (``options.controller``).
    gains : dict of str to float
        The channel's gains found (units of the controller's gains, e.g.
        :class:`quadsim.physics.params.PDGains`); the scenario's own if they met the
        specification already. When it is not met: the best found.
    initial_gains : dict of str to float
        The channel's gains in the scenario.
    metrics : StepMetrics
        The channel's step metrics with ``gains`` (NaN if that flight failed).
    initial_metrics : StepMetrics
        The same with the scenario's gains.
    met : bool
        True if every target is met with ``gains``.
    targets : tuple of Target
        The specification.
    evaluations : int
        Flights simulated.
    spec : RunSpec
        The scenario with ``gains``: ``spec.simulate()`` flies them.
    """

    channel: str
    controller: str
    gains: dict[str, float]
    initial_gains: dict[str, float]
    metrics: StepMetrics
    initial_metrics: StepMetrics
    met: bool
    targets: tuple[Target, ...]
    evaluations: int
    spec: RunSpec

    def as_dict(self) -> dict:
        """JSON-ready summary (NaN metrics as None)."""
        return {
            "scenario": self.spec.name,
            "channel": self.channel,
            "controller": self.controller,
            "targets": [str(t) for t in self.targets],
            "met": self.met,
            "gains": dict(self.gains),
            "initial_gains": dict(self.initial_gains),
            "metrics": {k: json_number(v) for k, v in self.metrics.as_dict().items()},
            "initial_metrics": {
                k: json_number(v) for k, v in self.initial_metrics.as_dict().items()
            },
            "evaluations": self.evaluations,
        }


def _scale(target: Target, amplitude: float) -> float:
    """Size a miss of ``target`` is measured against (units of its metric)."""
    if target.metric in ("rise_time", "settling_time", "peak_time"):
        floor = _TIME_FLOOR
    elif target.metric in ("overshoot", "undershoot"):
        floor = _PERCENT_FLOOR
    else:
        floor = _LEVEL_FLOOR * abs(amplitude)
    return max(abs(target.value), floor)


def _nan_metrics() -> StepMetrics:
    return StepMetrics(*([math.nan] * len(TARGET_METRICS)))


class _StopSearchError(Exception):
    """Raised inside the objective when the budget of flights is spent."""


def default_bounds(
    spec: RunSpec, channel: str, span: float = DEFAULT_SPAN
) -> dict[str, tuple[float, float]]:
    """Search range of each gain of ``channel``: its value in ``spec`` divided and times ``span``.

    A gain that is 0 in the scenario is centred instead on the value that makes
    the channel's hover loop critically damped at wn = 1 rad/s (wn²/b for a
    proportional gain, 2 ζ wn / b derivative, wn³/b integral, with b the loop's
    :attr:`~quadsim.analysis.linearisation.ChannelLoop.plant_gain`).
    """
    controller = tunable_controller(spec.options.controller)
    current = controller.read(spec)
    span = require_float("span", span)
    if span <= 1.0:
        raise ValueError(f"span must exceed 1, got {span!r}")
    bounds = {}
    plant_gain = None
    for name, role in controller.gains(channel):
        centre = current[name]
        if centre == 0.0:
            if plant_gain is None:
                plant_gain = channel_loops(spec.preset)[channel].plant_gain
            wn = _ZERO_GAIN_WN
            centre = {"p": wn**2, "d": 2.0 * _ZERO_GAIN_ZETA * wn, "i": wn**3}[role] / plant_gain
        bounds[name] = (centre / span, centre * span)
    return bounds


def _check_bounds(
    given: Mapping[str, tuple[float, float]], names: tuple[str, ...]
) -> dict[str, tuple[float, float]]:
    checked = {}
    for name, pair in given.items():
        if name not in names:
            raise ValueError(f"bounds: {name!r} is not a gain of this channel ({', '.join(names)})")
        try:
            low, high = pair
        except (TypeError, ValueError):
            raise ValueError(f"bounds.{name} must be a pair (low, high), got {pair!r}") from None
        low = require_float(f"bounds.{name} low", low, positive=True)
        high = require_float(f"bounds.{name} high", high, positive=True)
        if high <= low:
            raise ValueError(f"bounds.{name}: high ({high:g}) must exceed low ({low:g})")
        checked[name] = (low, high)
    return checked


def tune(
    spec: RunSpec,
    targets: str | Mapping | Sequence[Target],
    *,
    channel: str | None = None,
    bounds: Mapping[str, tuple[float, float]] | None = None,
    span: float = DEFAULT_SPAN,
    max_evaluations: int = DEFAULT_MAX_EVALUATIONS,
    margin: float = DEFAULT_MARGIN,
    seed: int = DEFAULT_SEED,
) -> TuneResult:
    """Find gains of one channel of a scenario that meet a step-response specification.

    Each candidate is flown as the scenario describes it (vehicle, manoeuvre
    and duration, every model option; the other channels' gains unchanged) and
    the channel's response is measured with :func:`quadsim.step_metrics` from
    the step time. The search is scipy's differential evolution over the
    logarithms of the channel's gains within ``bounds``, started from the
    scenario's gains, with a fixed seed: the same call gives the same gains.

    It minimises a cost in three tiers. A candidate that misses a target costs
    the sum of its misses, each divided by max(|bound|, floor) (floors 0.01 s,
    1 %, 1 % of the step); one that meets every target but with less than
    ``margin`` of that scale to spare on its tightest costs between -1 and 0;
    one that meets them all with the margin costs between -2 and -1, less the
    closer its gains are to the scenario's (root-mean-square log ratio). So the
    answer is the smallest change of the gains that meets the specification
    with room to spare. Scenario gains that already do are returned after one
    flight.

    Parameters
    ----------
    spec : RunSpec
        The scenario (:func:`quadsim.io.scenario_file.load_scenario`); its
        controller must have tunable gains (:data:`TUNABLE_CONTROLLERS`).
    targets : str, dict or sequence of Target
        The specification, e.g. ``"settling_time<=1.5,overshoot<=5"``
        (:func:`parse_targets`).
    channel : str, optional
        ``"altitude"``, ``"roll"``, ``"pitch"`` or ``"yaw"``; default the one
        the scenario steps (:func:`select_channel`).
    bounds : dict of str to (float, float), optional
        Search range (gain units, both > 0) of any of the channel's gains;
        the others get :func:`default_bounds`.
    span : float
        Factor either side of the scenario's gain of the default ranges (> 1).
    max_evaluations : int
        Flights simulated at most (a 10 s flight at 1 ms takes about 1.5 ms).
    margin : float
        Room wanted on each target, as a fraction of its scale (≥ 0).
    seed : int
        Seed of the search.

    Returns
    -------
    TuneResult
        The gains found, their metrics and whether the targets are met; when
        they cannot be met within the bounds and budget, ``met`` is False and
        the gains are the best found (the smallest total miss).

    Raises
    ------
    ValueError
        For a spec that is not a RunSpec, bad targets, channel, bounds, span,
        margin or budget, naming them, before any flight.
    """
    from scipy.optimize import differential_evolution

    from quadsim.sim.simulation import simulate

    if not isinstance(spec, RunSpec):
        raise ValueError(f"spec must be a RunSpec (from load_scenario), got {spec!r}")
    parsed = parse_targets(targets)
    controller = tunable_controller(spec.options.controller)
    chosen_channel = select_channel(spec, channel)
    names = tuple(name for name, _ in controller.gains(chosen_channel))
    if isinstance(max_evaluations, bool) or not isinstance(max_evaluations, int):
        raise ValueError(f"max_evaluations must be an integer, got {max_evaluations!r}")
    if max_evaluations < 1:
        raise ValueError(f"max_evaluations must be at least 1, got {max_evaluations!r}")
    margin = require_float("margin", margin, nonnegative=True)
    ranges = default_bounds(spec, chosen_channel, span)
    ranges.update(_check_bounds(bounds or {}, names))

    position = CHANNELS.index(chosen_channel)
    index = CHANNEL_STATE_INDEX[position]
    scales = np.array([_scale(t, spec.scenario.amplitudes[position]) for t in parsed])
    initial = {name: controller.read(spec)[name] for name in names}
    log_low = np.array([math.log(ranges[name][0]) for name in names])
    log_high = np.array([math.log(ranges[name][1]) for name in names])
    # Changes are measured from the scenario's gains, or from the middle of the range
    # for a gain outside it (a gain of 0); the search starts there.
    with np.errstate(divide="ignore"):
        log_initial = np.log([initial[name] for name in names])
    inside = (log_initial >= log_low) & (log_initial <= log_high)
    reference = np.where(inside, log_initial, 0.5 * (log_low + log_high))
    farthest = np.sqrt(np.mean(np.maximum(log_high - reference, reference - log_low) ** 2))

    def cost_of(gains: dict[str, float], log_gains: np.ndarray) -> tuple[float, StepMetrics]:
        """Cost and metrics of one flight (the tiers of the docstring)."""
        candidate = controller.write(spec, gains)
        result = simulate(candidate.preset, candidate.scenario, candidate.options)
        if not result.success:
            return _FAILED_PENALTY, _nan_metrics()
        y = result.states[:, index]
        metrics = step_metrics(result.t, y, step_time=spec.scenario.step_time)
        slack = np.array([target.slack(metrics) for target in parsed]) / scales
        undefined = np.isnan(slack)
        missed = float(np.maximum(-slack[~undefined], 0.0).sum())
        if undefined.any() or missed > 0.0:
            return _UNDEFINED_PENALTY * int(undefined.sum()) + missed, metrics
        tightest = float(slack.min())
        if tightest < margin:
            return -tightest / margin, metrics
        change = math.sqrt(float(np.mean((log_gains - reference) ** 2)))
        return -2.0 + change / farthest, metrics

    # Flights of this call by log-gains, and the best so far: local, so calls are independent.
    flown: dict[tuple[float, ...], tuple[float, StepMetrics]] = {}
    best: list = []  # [cost, gains, metrics]

    def record(key: tuple, gains: dict[str, float], log_gains: np.ndarray) -> float:
        if len(flown) >= max_evaluations:
            raise _StopSearchError
        flown[key] = cost_of(gains, log_gains)
        cost, metrics = flown[key]
        if not best or cost < best[0]:
            best[:] = [cost, gains, metrics]
        return cost

    def objective(log_gains: np.ndarray) -> float:
        key = tuple(float(v) for v in log_gains)
        if key in flown:
            return flown[key][0]
        gains = {name: math.exp(v) for name, v in zip(names, key, strict=True)}
        return record(key, gains, np.asarray(log_gains))

    # The scenario's gains are flown as given, not through exp(log(gain)).
    initial_key = tuple(float(v) for v in reference) if inside.all() else ("scenario",)
    try:
        if record(initial_key, dict(initial), reference) > -2.0:
            differential_evolution(
                objective,
                bounds=list(zip(log_low, log_high, strict=True)),
                x0=reference,
                seed=seed,
                popsize=_POPULATION,
                # The budget or the population's convergence ends the search, not maxiter.
                maxiter=max_evaluations,
                polish=False,
                updating="immediate",
            )
    except _StopSearchError:
        pass
    _, gains, metrics = best
    met = all(target.met(metrics) for target in parsed)
    return TuneResult(
        channel=chosen_channel,
        controller=controller.name,
        gains=gains,
        initial_gains=initial,
        metrics=metrics,
        initial_metrics=flown[initial_key][1],
        met=met,
        targets=parsed,
        evaluations=len(flown),
        spec=controller.write(spec, gains),
    )


def metric_unit(metric: str, channel: str) -> str:
    """Unit of a step metric of ``channel``: s, %, or the channel's (m, rad)."""
    if metric in ("rise_time", "settling_time", "peak_time"):
        return "s"
    if metric in ("overshoot", "undershoot"):
        return "%"
    return "m" if channel == "altitude" else "rad"


def format_tune_result(result: TuneResult) -> str:
    """The gains found and what they achieve, as ``quadsim tune`` prints them."""
    lines = [f"{'gain':<24} {'scenario':>12} {'tuned':>12}"]
    for name, value in result.gains.items():
        lines.append(f"{name:<24} {result.initial_gains[name]:>12.6g} {value:>12.6g}")
    lines.append("")
    lines.append(f"{'target':<24} {'scenario':>12} {'tuned':>12}")
    for target in result.targets:
        before = getattr(result.initial_metrics, target.metric)
        after = getattr(result.metrics, target.metric)
        verdict = "met" if target.met(result.metrics) else "NOT met"
        label = f"{target.text} {metric_unit(target.metric, result.channel)}"
        lines.append(f"{label:<24} {before:>12.6g} {after:>12.6g}  {verdict}")
    m, level = result.metrics, metric_unit("peak", result.channel)
    lines.append("")
    lines.append(
        f"tuned {result.channel} step: rise {m.rise_time:.4g} s, settling {m.settling_time:.4g} s, "
        f"overshoot {m.overshoot:.4g} %, peak {m.peak:.6g} {level} at {m.peak_time:.4g} s"
    )
    return "\n".join(lines)
