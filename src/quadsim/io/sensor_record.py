"""Reading one column of a sensor's record, sampled at a uniform rate, for its Allan deviation.

A record is a CSV file with a header row, a time column ``t`` in seconds and numbers, or a
run folder, whose files are tried in :data:`RUN_FOLDER_RECORDS` order: ``sensors.csv`` (the
onboard sensors' readings), then ``trajectory.csv``. In a ``sensors.csv`` the rows where the
column's sensor did not sample (``nan``) are left out: the rest are that sensor's samples.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from quadsim.analysis.allan import MIN_SAMPLES
from quadsim.io.run_folder import SENSORS_FILE, TRAJECTORY_FILE, read_header

#: The files of a run folder a record is read from, the first that has the column.
RUN_FOLDER_RECORDS = (SENSORS_FILE, TRAJECTORY_FILE)
#: The time column's name.
TIME_COLUMN = "t"
#: How far a step of ``t`` may be from the mean step, relative to it: a CSV rounds its times,
#: but a dropped or repeated sample (a step of 0 or 2) is refused, since the Allan deviation
#: assumes equal spacing.
STEP_TOLERANCE = 0.01


@dataclass(frozen=True)
class SensorRecord:
    """One column of a record.

    Attributes
    ----------
    values : numpy.ndarray
        The column, shape (n,), finite, in its file's unit.
    rate : float
        The sample rate (Hz): (n - 1) over the time the record spans.
    path : pathlib.Path
        The file it was read from.
    column : str
        The column's name.
    """

    values: np.ndarray
    rate: float
    path: Path
    column: str


def _record_file(path: Path, column: str) -> Path:
    """The file of ``path`` (a CSV file or a run folder) that holds ``column``."""
    if not path.is_dir():
        if not path.is_file():
            raise ValueError(f"{path}: no such file or folder")
        return path
    files = [path / name for name in RUN_FOLDER_RECORDS if (path / name).is_file()]
    if not files:
        raise ValueError(f"{path}: a folder without {' or '.join(RUN_FOLDER_RECORDS)}")
    return next((file for file in files if column in read_header(file)), files[0])


def read_sensor_record(path: str | os.PathLike, column: str) -> SensorRecord:
    """Read the column ``column`` and the time column ``t`` of a CSV file or a run folder.

    Parameters
    ----------
    path : path-like
        A CSV file with a header row, or a run folder (:data:`RUN_FOLDER_RECORDS`).
    column : str
        The column's name in the header row.

    Returns
    -------
    SensorRecord

    Raises
    ------
    ValueError
        In one line naming the file: no such file, not text, no header, no ``t`` column,
        no such column (the columns there are named), a cell that is not a number, a
        value that is not finite, fewer than ``MIN_SAMPLES`` samples, ``t`` that does not
        increase or is not uniform (within :data:`STEP_TOLERANCE` of its mean step).
    """
    file = _record_file(Path(path), column)
    names = read_header(file)
    if TIME_COLUMN not in names:
        raise ValueError(f"{file}: no time column {TIME_COLUMN!r} (s) in the header row")
    if column not in names:
        raise ValueError(f"{file}: no column {column!r}; the columns are {', '.join(names)}")
    try:
        columns = (names.index(TIME_COLUMN), names.index(column))
        table = np.loadtxt(
            file, delimiter=",", skiprows=1, usecols=columns, ndmin=2, encoding="utf-8"
        )
    except ValueError as error:
        text = str(error).splitlines()[0] if str(error) else "not a table of numbers"
        raise ValueError(f"{file}: {text}") from None
    t, values = table[:, 0], table[:, 1]
    if file.name == SENSORS_FILE:
        # A slower sensor's column is nan between its samples.
        t, values = t[~np.isnan(values)], values[~np.isnan(values)]
    for name, data in ((TIME_COLUMN, t), (column, values)):
        bad = np.flatnonzero(~np.isfinite(data))
        if bad.size:
            raise ValueError(f"{file}: {name} is {data[bad[0]]} in row {bad[0] + 2}")
    if t.size < MIN_SAMPLES:
        raise ValueError(
            f"{file}: {t.size} samples; an Allan deviation needs at least {MIN_SAMPLES}"
        )
    step = np.diff(t)
    if np.any(step <= 0.0):
        row = int(np.argmax(step <= 0.0)) + 3
        raise ValueError(f"{file}: t does not increase at row {row}")
    mean = (t[-1] - t[0]) / (t.size - 1)
    off = np.abs(step - mean) > STEP_TOLERANCE * mean
    if np.any(off):
        row = int(np.argmax(off)) + 3
        raise ValueError(
            f"{file}: t is not uniform: its step at row {row} is {step[row - 3]:g} s, the "
            f"mean step {mean:g} s (a dropped sample?); the Allan deviation needs equal steps"
        )
    return SensorRecord(values=values, rate=1.0 / mean, path=file, column=column)
