"""Parameter sweeps and Monte Carlo studies: specs, running on Dask, the chunk
store, summaries and figures.

Running a sweep needs the ``sweep`` extra (Dask and pyarrow):
``pip install 'quadsim[sweep]'``. Reading and checking a spec does not.
"""

from __future__ import annotations

import importlib

#: The modules a sweep's run needs beyond quadsim's own dependencies.
EXTRA_MODULES = ("dask", "distributed", "pyarrow")


class MissingExtraError(ValueError):
    """A sweep was asked for without the ``sweep`` extra installed; the text says what to do."""


def require_sweep_extra() -> None:
    """Raise :class:`MissingExtraError` unless Dask and pyarrow can be imported."""
    missing = []
    for name in EXTRA_MODULES:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    if missing:
        raise MissingExtraError(
            f"sweeps need {', '.join(missing)} (the sweep extra): pip install 'quadsim[sweep]'"
        )
