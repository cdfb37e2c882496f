"""Calls of a compiled function that skip numba's typing of arguments typed before.

numba types the arguments of every call before it picks the machine code: arrays
quickly, in C, but a named tuple field by field, in Python. The environments' step
(:func:`quadsim.engine.env_kernel.step_envs`) takes about 70 arrays in its bundles,
whose typing took 13 µs of every call (measured at one vehicle, where the whole call
took 22 µs), against 2.7 µs for the call of the machine code itself.

:class:`ResolvedCall` keeps, for the argument objects of a call, the machine code numba
picked for them (``Dispatcher.get_overload`` of their types). A later call with the very
same objects, which the caller keeps (its bundles are named tuples: immutable, their
arrays keep their types), goes to that machine code directly; any other call is typed as
numba types it, and compiles when it must (with :mod:`quadsim._jit.notice`'s line). An
object is known by its identity while the call's entry holds it, so an identity is never
that of another object.
"""

from __future__ import annotations

#: Argument sets kept per function: the environments alternate between two (a step that
#: restarts vehicles and one that does not).
KEPT = 4


class ResolvedCall:
    """``dispatcher(*args)``, going straight to the machine code of argument objects seen
    before.

    Parameters
    ----------
    dispatcher : numba.core.registry.CPUDispatcher
        A function compiled with ``@njit``.
    """

    def __init__(self, dispatcher) -> None:
        self._dispatcher = dispatcher
        #: ids of the arguments -> (the arguments, held alive, and their machine code)
        self._known: dict[tuple, tuple] = {}

    def __call__(self, *args):
        key = tuple(map(id, args))
        known = self._known.get(key)
        if known is not None:
            return known[1](*args)
        result = self._dispatcher(*args)  # typed, compiled or loaded as numba does
        types = tuple(self._dispatcher.typeof_pyval(value) for value in args)
        # Only an exact match is kept: numba may have run machine code compiled for other
        # types it converts these to, which is then typed again at each call.
        if types in self._dispatcher.overloads:
            if len(self._known) >= KEPT:
                self._known.clear()
            entry = self._dispatcher.get_overload(types)
            self._known[key] = (args, entry)
        return result
