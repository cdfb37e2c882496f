"""Real flights in: flight logs read into quadsim's run-folder format (docs/flight-logs.md).

:mod:`~quadsim.logs.ulog` reads a PX4 ULog (with ``pyulog``, the ``quadsim[logs]`` extra) by
one declaration of what it takes from which topic (:data:`~quadsim.logs.ulog.QUANTITIES`);
:mod:`~quadsim.logs.frames` turns PX4's frames into quadsim's;
:mod:`~quadsim.logs.resample` puts every series on one clock by documented rules; and
:mod:`~quadsim.logs.importing` writes the run folder that ``quadsim log`` makes; and
:mod:`~quadsim.logs.ulog_write` writes a simulated flight as a PX4 ULog (the round trip's).
"""
