"""Controllers (the seed's PD, PID, cascade, geometric, LQR, rate PID): their configurations,
their registry and compiled dispatch, the reference trajectories the tracking ones follow, and
what a user needs to add their own controller (docs/control.md, "Your own controller"):

- :func:`register` (and :func:`unregister`) a law under a ``controller.type`` name;
- :class:`ControlInput`, what the law reads at each control sample;
- :class:`Configuration` and :func:`param`, to declare its parameters once;
  :func:`block_of` gives where the law finds them in ``ControlInput.params``;
- ``layout`` (``from quadsim.control import layout``), the indices of the state, setpoints,
  vehicle and controller arrays;
- :func:`cos` and :func:`backward_difference`, the cosine and the derivative quadsim's own
  laws use (a law that uses them computes what the built-in ones compute, to the bit).
"""

from quadsim._jit import layout  # noqa: F401  (re-exported for laws: not in __all__, a module)
from quadsim._jit.trig import cos
from quadsim._util.declare import block_of, param
from quadsim.control.config import Configuration
from quadsim.control.controllers import backward_difference
from quadsim.control.custom import ControlInput
from quadsim.control.registry import register, unregister

__all__ = [
    "Configuration",
    "ControlInput",
    "backward_difference",
    "block_of",
    "cos",
    "param",
    "register",
    "unregister",
]
