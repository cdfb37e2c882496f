"""The Allan deviation of an inertial sensor's record, and the noise terms fitted to it.

A gyroscope's rate (rad/s) or an accelerometer's specific force (m/s^2), recorded at
rest at ``rate`` Hz, is integrated into an angle (velocity) and the overlapping Allan
variance is formed from its second differences (IEEE Std 952-1997, Annex C; IEEE Std
1554-2005; El-Sheimy, Hou and Niu, "Analysis and modeling of inertial sensors using Allan
variance", IEEE Trans. Instrum. Meas. 57(1), 2008)::

    theta_k = (1 / rate) * (y_0 + ... + y_(k-1)),      theta_0 = 0
    sigma^2(tau) = sum_k (theta_(k+2m) - 2 theta_(k+m) + theta_k)^2 / (2 tau^2 (n + 1 - 2m))

at the cluster times ``tau = m / rate``. On a log-log plot each noise term of the
sensor's error has its own slope, and its coefficient is read off the line of that slope
(IEEE 952, Table C.2; El-Sheimy et al., Table 1), in SI units of the record's unit u:

- white noise (angle / velocity random walk), slope -1/2: ``sigma(tau) = N / sqrt(tau)``,
  N the **noise density** in u/sqrt(Hz), read at tau = 1 s. It is the square root of the
  two-sided power spectral density of the rate, so one sample of white noise at ``rate``
  Hz has the standard deviation ``N sqrt(rate)`` (:func:`white_noise_std`);
- bias instability (flicker noise), slope 0: the floor of the curve,
  ``sigma_min = B sqrt(2 ln 2 / pi) ~ 0.664 B``, B the **bias instability** in u;
- rate / acceleration random walk (the bias's random walk), slope +1/2:
  ``sigma(tau) = K sqrt(tau / 3)``, K the **random walk** in u sqrt(Hz), read at tau = 3 s;
  the bias then moves by ``K / sqrt(rate)`` per sample (:func:`random_walk_step_std`).

Each term is fitted where its slope holds (:func:`fit_noise`), not from the standard
deviation: a real sensor's output is low-pass filtered, so its shortest cluster times are
not white and its variance is not ``N^2 rate``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadsim.physics.sensor_config import BIAS_FLOOR

#: Fewest samples of a record whose Allan deviation is computed (its longest cluster
#: time is then about 11 samples).
MIN_SAMPLES = 100
#: Cluster times per decade of the default list (:func:`default_taus`).
TAUS_PER_DECADE = 10
#: The longest default cluster holds at most ``n // LONGEST_CLUSTER_FRACTION`` samples:
#: 9 independent clusters, whose deviation is known to about 25 % (El-Sheimy et al., eq. 8).
LONGEST_CLUSTER_FRACTION = 9
#: Cluster time (s) at which the white noise's line gives the noise density N.
NOISE_DENSITY_TAU = 1.0
#: Cluster time (s) at which the random walk's line, ``K sqrt(tau / 3)``, gives K.
RANDOM_WALK_TAU = 3.0
#: The local slope of log sigma against log tau is "near" that of a term within this.
SLOPE_TOLERANCE = 0.08
#: The local slope is the least-squares slope over this many decades of tau around a point
#: (half on each side): short enough to follow a bend, long enough to average the scatter.
SLOPE_WINDOW_DECADES = 0.4
#: Fewest cluster times a term's line is fitted over.
MIN_FIT_POINTS = 3


@dataclass(frozen=True)
class AllanDeviation:
    """The overlapping Allan deviation of a record (:func:`allan_deviation`).

    Attributes
    ----------
    tau : numpy.ndarray
        Cluster times (s), shape (t,), increasing.
    adev : numpy.ndarray
        The Allan deviation at each ``tau``, in the record's unit: shape (t,) for a 1-D
        record, (t, k) for k axes.
    clusters : numpy.ndarray
        Independent (non-overlapping) clusters of the record at each ``tau``,
        ``n // m``, shape (t,).
    error : numpy.ndarray
        The relative standard error of ``adev`` at each ``tau``,
        ``1 / sqrt(2 (clusters - 1))`` (El-Sheimy et al. 2008, eq. 8), shape (t,).
    rate : float
        The record's sample rate (Hz).
    samples : int
        The record's number of samples n.
    """

    tau: np.ndarray
    adev: np.ndarray
    clusters: np.ndarray
    error: np.ndarray
    rate: float
    samples: int


@dataclass(frozen=True)
class NoiseTerm:
    """One fitted noise term (:class:`NoiseFit`).

    Attributes
    ----------
    value : float or None
        The coefficient in SI units (see :class:`NoiseFit`); None when the record does
        not show the term.
    taus : tuple of float or None
        The range of cluster times (s) it was fitted over or read at, (first, last).
    reason : str
        Why it is not determined ("" when it is).
    """

    value: float | None
    taus: tuple[float, float] | None
    reason: str = ""


@dataclass(frozen=True)
class NoiseFit:
    """The noise terms of a record (:func:`fit_noise`), u being the record's unit.

    Attributes
    ----------
    noise_density : NoiseTerm
        N, u/sqrt(Hz) (rad/s/sqrt(Hz) for a gyroscope, m/s^2/sqrt(Hz) for an
        accelerometer): the line of slope -1/2 at tau = 1 s.
    bias_instability : NoiseTerm
        B, u: the floor of the deviation divided by ``sqrt(2 ln 2 / pi)``.
    random_walk : NoiseTerm
        K, u sqrt(Hz): the line of slope +1/2 at tau = 3 s.
    """

    noise_density: NoiseTerm
    bias_instability: NoiseTerm
    random_walk: NoiseTerm


def white_noise_std(noise_density: float, rate: float) -> float:
    """The standard deviation of one sample of white noise of density N sampled at ``rate``.

    ``N sqrt(rate)``: the mean of the m samples of a cluster of tau = m / rate s has
    the standard deviation ``N sqrt(rate) / sqrt(m) = N / sqrt(tau)``, the line of the
    noise density (module docstring); its two-sided spectral density is N^2.

    Parameters
    ----------
    noise_density : float
        N, u/sqrt(Hz).
    rate : float
        Sample rate (Hz).

    Returns
    -------
    float
        The standard deviation, u.
    """
    return noise_density * math.sqrt(rate)


def random_walk_step_std(random_walk: float, rate: float) -> float:
    """The standard deviation of a random walk's step per sample: ``K / sqrt(rate)``.

    A bias ``b' = K w(t)``, w white of unit two-sided density, moves by
    ``K sqrt(1 / rate)`` per sample; its Allan deviation is ``K sqrt(tau / 3)``.

    Parameters
    ----------
    random_walk : float
        K, u sqrt(Hz).
    rate : float
        Sample rate (Hz).

    Returns
    -------
    float
        The standard deviation of one step, u.
    """
    return random_walk / math.sqrt(rate)


def default_taus(samples: int, rate: float) -> np.ndarray:
    """About :data:`TAUS_PER_DECADE` cluster times per decade, log spaced, from one sample
    to ``samples // LONGEST_CLUSTER_FRACTION`` samples (s), each a whole number of samples."""
    longest = max(1, samples // LONGEST_CLUSTER_FRACTION)
    count = max(1, math.ceil(TAUS_PER_DECADE * math.log10(longest)) + 1)
    m = np.unique(np.round(np.logspace(0.0, math.log10(longest), count)).astype(np.int64))
    return m / rate


def _clusters_of(taus, rate: float, samples: int) -> np.ndarray:
    """The cluster sizes m (samples) of the cluster times ``taus``; bad ones refused."""
    m = np.asarray(taus, dtype=np.float64).ravel() * rate
    whole = np.round(m)
    if m.size == 0 or not np.all(np.isfinite(m)):
        raise ValueError("taus must be finite cluster times (s)")
    if np.any(np.abs(m - whole) > 1e-6 * np.maximum(whole, 1.0)) or np.any(whole < 1):
        raise ValueError(f"each tau must be a whole number (>= 1) of samples of 1/{rate:g} s")
    if np.any(np.diff(whole) <= 0):
        raise ValueError("taus must increase")
    if whole[-1] > (samples - 1) // 2:
        raise ValueError(
            f"tau = {whole[-1] / rate:g} s is longer than half the record "
            f"({samples} samples at {rate:g} Hz)"
        )
    return whole.astype(np.int64)


def allan_deviation(samples, rate: float, taus=None) -> AllanDeviation:
    """The overlapping Allan deviation of a rate or specific-force record.

    Computed from the record's integral (angle or velocity, a cumulative sum) by the
    formula of the module docstring: O(n) per cluster time. Equals ``allantools.oadev``
    with ``data_type="freq"``.

    Parameters
    ----------
    samples : array_like
        The record, in its unit u (rad/s, m/s^2): shape (n,), or (n, k) for k axes;
        finite, at least :data:`MIN_SAMPLES` samples.
    rate : float
        Sample rate (Hz), positive.
    taus : array_like, optional
        Cluster times (s), increasing, each a whole number of samples and at most half
        the record. Default :func:`default_taus`.

    Returns
    -------
    AllanDeviation

    Raises
    ------
    ValueError
        For a record that is not 1-D or 2-D, too short or not finite, a rate that is
        not a positive number, or a tau that is not a whole number of samples, does not
        increase or is longer than half the record.
    """
    record = np.asarray(samples, dtype=np.float64)
    if record.ndim not in (1, 2):
        raise ValueError(f"samples must be of shape (n,) or (n, k), got {record.shape}")
    n = record.shape[0]
    if n < MIN_SAMPLES:
        raise ValueError(f"an Allan deviation needs at least {MIN_SAMPLES} samples, got {n}")
    if not np.all(np.isfinite(record)):
        first = int(np.argmax(~np.isfinite(record).reshape(n, -1).all(axis=1)))
        raise ValueError(f"sample {first} is not a finite number")
    if not (rate > 0.0 and math.isfinite(rate)):
        raise ValueError(f"rate must be a positive number of Hz, got {rate!r}")
    m_all = _clusters_of(default_taus(n, rate) if taus is None else taus, rate, n)
    # The integral (angle, velocity) at the n + 1 sample boundaries, theta_0 = 0.
    # The record's mean is taken out first: it cancels in every second difference, and
    # without it the sum grows with n and its rounding error swamps a small noise.
    centred = record - record.mean(axis=0)
    theta = np.concatenate((np.zeros((1, *record.shape[1:])), np.cumsum(centred, axis=0))) / rate
    adev = np.empty((m_all.size, *record.shape[1:]))
    for i, m in enumerate(m_all):
        # Every start k, one sample apart: the overlapping estimator.
        second = theta[2 * m :] - 2.0 * theta[m:-m] + theta[: -2 * m]
        tau = m / rate
        adev[i] = np.sqrt(np.mean(second**2, axis=0) / (2.0 * tau**2))
    clusters = n // m_all
    return AllanDeviation(
        tau=m_all / rate,
        adev=adev,
        clusters=clusters,
        error=1.0 / np.sqrt(2.0 * np.maximum(clusters - 1, 1)),
        rate=float(rate),
        samples=n,
    )


def local_slopes(result: AllanDeviation, axis: int | None = None) -> np.ndarray:
    """The local slope of log adev against log tau at each cluster time.

    The least-squares slope over the points within :data:`SLOPE_WINDOW_DECADES` of tau
    around each one, weighted by their clusters (the inverse of log adev's variance).

    Parameters
    ----------
    result : AllanDeviation
    axis : int, optional
        The axis of a (t, k) deviation; none for a 1-D one.

    Returns
    -------
    numpy.ndarray
        Shape (t,), dimensionless: -1/2 for white noise, 0 at the floor, +1/2 for a
        random walk.
    """
    x = np.log10(result.tau)
    y = np.log10(_one_axis(result, axis))
    weight = result.clusters - 1.0
    slopes = np.full(x.size, np.nan)
    for i in range(x.size):
        near = np.abs(x - x[i]) <= SLOPE_WINDOW_DECADES / 2.0 + 1e-12
        if np.count_nonzero(near) < 2:
            continue
        w = weight[near]
        xm = np.average(x[near], weights=w)
        ym = np.average(y[near], weights=w)
        spread = np.sum(w * (x[near] - xm) ** 2)
        if spread > 0.0:
            slopes[i] = np.sum(w * (x[near] - xm) * (y[near] - ym)) / spread
    return slopes


def _one_axis(result: AllanDeviation, axis: int | None) -> np.ndarray:
    if result.adev.ndim == 1:
        if axis not in (None, 0):
            raise ValueError(f"axis {axis}: the deviation is of one axis")
        return result.adev
    if axis is None:
        raise ValueError(f"the deviation has {result.adev.shape[1]} axes: give axis")
    return result.adev[:, axis]


def _longest_run(mask: np.ndarray) -> slice | None:
    """The longest run of True in ``mask`` (the first of equal ones), as a slice."""
    best, start = None, None
    for i, flag in enumerate([*mask, False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if best is None or i - start > best.stop - best.start:
                best = slice(start, i)
            start = None
    return best


def _line(result, adev, slopes, target: float, at: float, name: str) -> NoiseTerm:
    """The line of slope ``target`` through the deviation where the local slope is within
    :data:`SLOPE_TOLERANCE` of it, read at tau = ``at`` s."""
    run = _longest_run(np.abs(slopes - target) <= SLOPE_TOLERANCE)
    if run is None or run.stop - run.start < MIN_FIT_POINTS:
        return NoiseTerm(
            None, None, f"no range of {MIN_FIT_POINTS} cluster times with slope {target:+g}"
            f" (+-{SLOPE_TOLERANCE:g}) in {result.tau[0]:g}-{result.tau[-1]:g} s: "
            f"the record does not show the {name}",
        )  # fmt: skip
    tau = result.tau[run]
    # log adev = log c + target log tau: c is the mean of log adev - target log tau over the
    # range, each cluster time counted once. Weighting by clusters (the inverse variance)
    # would let the range's shortest end decide, where a filtered sensor's white noise is
    # still bent (its deviation approaches N / sqrt(tau) as 1 - O(filter time / tau)).
    offset = np.mean(np.log(adev[run]) - target * np.log(tau))
    return NoiseTerm(float(np.exp(offset) * at**target), (float(tau[0]), float(tau[-1])))


def fit_noise(result: AllanDeviation, axis: int | None = None) -> NoiseFit:
    """Fit white noise, bias instability and random walk to an Allan deviation.

    Each term is fitted where its slope holds (IEEE 952, Annex C; El-Sheimy et al. 2008):

    - the noise density N on the longest range of cluster times whose local slope
      (:func:`local_slopes`) is -1/2 within :data:`SLOPE_TOLERANCE`, by the line of
      slope -1/2 through it (least squares in log-log, each cluster time counted once),
      read at tau = 1 s;
    - the random walk K likewise on the slope +1/2, the line ``K sqrt(tau / 3)`` read at
      tau = 3 s;
    - the bias instability B from the deviation's minimum, ``B = min / 0.664``, when the
      minimum is a floor: the curve falls before it and flattens or rises after it.

    A term the record does not show (too short for the +1/2 slope, a floor still
    falling at the longest tau) is None, with the reason.

    Parameters
    ----------
    result : AllanDeviation
    axis : int, optional
        The axis of a (t, k) deviation; none for a 1-D one.

    Returns
    -------
    NoiseFit
        In SI units of the record's unit u: N in u/sqrt(Hz), B in u, K in u sqrt(Hz).
    """
    adev = _one_axis(result, axis)
    slopes = local_slopes(result, axis)
    white = _line(result, adev, slopes, -0.5, NOISE_DENSITY_TAU, "white noise")
    walk = _line(result, adev, slopes, 0.5, RANDOM_WALK_TAU, "random walk")
    lowest = int(np.argmin(adev))
    tau = float(result.tau[lowest])
    if lowest == adev.size - 1 and not slopes[lowest] > -SLOPE_TOLERANCE:
        bias = NoiseTerm(
            None, None, f"the deviation still falls at the longest tau ({tau:g} s): the floor "
            f"lies beyond the record; B < {adev[lowest] / BIAS_FLOOR:.3g}",
        )  # fmt: skip
    elif lowest == 0:
        bias = NoiseTerm(None, None, "the deviation rises from the shortest tau: no floor seen")
    else:
        bias = NoiseTerm(float(adev[lowest] / BIAS_FLOOR), (tau, tau))
    return NoiseFit(noise_density=white, bias_instability=bias, random_walk=walk)


#: The keys of a sensor table :func:`noise_toml` writes (the fields of :class:`NoiseFit`),
#: with the units of their values, u the record's.
TOML_KEYS = (
    ("noise_density", "u/sqrt(Hz)"),
    ("bias_instability", "u"),
    ("random_walk", "u*sqrt(Hz)"),
)


def noise_toml(fit: NoiseFit, unit: str = "u") -> str:
    """The lines of a sensor table that the fitted terms give, in TOML.

    A determined term is ``key = value  # unit, where it was fitted``; one the record
    does not show is a comment line with the reason.

    Parameters
    ----------
    fit : NoiseFit
    unit : str
        The record's unit, for the comments (``"rad/s"``, ``"m/s^2"``).

    Returns
    -------
    str
        Three lines, each ending in a newline.
    """
    lines = []
    for key, units in TOML_KEYS:
        term = getattr(fit, key)
        shown = units.replace("u", unit, 1)
        if term.value is None:
            lines.append(f"# {key}: not determined: {term.reason}")
            continue
        first, last = term.taus
        where = f"tau = {first:.4g} s" if first == last else f"tau {first:.4g}-{last:.4g} s"
        lines.append(f"{key} = {term.value:.6g}  # {shown}, from {where}")
    return "\n".join(lines) + "\n"
