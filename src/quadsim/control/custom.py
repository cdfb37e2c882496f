"""A user's own control law, compiled into quadsim's loops without forking the package.

A law is a numba function of one :class:`ControlInput` returning the inputs U1..U4 and
its new memory::

    @numba.njit
    def law(c):
        ...
        return (U1, U2, U3, U4), c.memory

:class:`CompiledLaw` compiles it for :data:`LAW_SIGNATURE`; the loops take its
:attr:`~CompiledLaw.address`, an integer, and make it a numba first-class function
(``types.FunctionType``) with :func:`law_at`: the loops, compiled and cached once, call
whichever law a flight names through that pointer, so a new law costs its own compile
(a second or so), not the loops'. An integer, not the object: numba types an object
argument in Python at every call (13 us, a tenth of an environment's step), an integer
in C. A flight that flies no user law carries :data:`NO_LAW`, whose NaN inputs stop a
flight that would call it by mistake.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import NamedTuple

import numba
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload, typeof_impl

from quadsim._jit import layout


class ControlInput(NamedTuple):
    """What a control law reads at one control sample (kernel layouts of ``layout``).

    A numba function reads the fields by name (``c.state[layout.Z]``); the indices of
    the state, setpoint and reference entries are those of :mod:`quadsim._jit.layout`.
    """

    t: float  #: time of the sample (s)
    h: float  #: control interval (s)
    first: bool  #: the first sample: no previous measurement, derivatives are 0
    state: tuple  #: measured Euler-angle state, 12 floats (layout.STATE_NAMES)
    previous: tuple  #: the measurement one control sample earlier (12)
    setpoint: tuple  #: z (m), phi, theta, psi (rad) desired now (layout.SP_*)
    reference: tuple  #: the trajectory's row now (layout.REF_*): position, velocity, ...
    memory: tuple  #: the law's own memory, layout.N_CONTROLLER_STATE floats, 0 at t = 0
    params: tuple  #: the controller array (layout.N_CTRL): its block from layout.CTRL_BLOCK
    vehicle: tuple  #: the vehicle as the controller assumes it: layout.PARAM_FIELDS, 8 floats


def _floats(n: int):
    return types.UniTuple(types.float64, n)


#: The numba type of :class:`ControlInput` and a law's signature.
CONTROL_INPUT_TYPE = types.NamedTuple(
    (
        types.float64, types.float64, types.boolean,
        _floats(layout.N_STATE), _floats(layout.N_STATE), _floats(layout.N_SETPOINT),
        _floats(layout.N_REFERENCE), _floats(layout.N_CONTROLLER_STATE),
        _floats(layout.N_CTRL), _floats(len(layout.PARAM_FIELDS)),
    ),
    ControlInput,
)  # fmt: skip
LAW_SIGNATURE = types.Tuple((_floats(layout.N_INPUT), _floats(layout.N_CONTROLLER_STATE)))(
    CONTROL_INPUT_TYPE
)
#: The numba type of every :class:`CompiledLaw`: one function type, so that the loops
#: compile once for all laws.
LAW_TYPE = types.FunctionType(LAW_SIGNATURE)


class LawError(ValueError):
    """A control law that cannot be compiled for :data:`LAW_SIGNATURE`."""


class CompiledLaw(types.WrapperAddressProtocol):
    """A law compiled for :data:`LAW_SIGNATURE`, passed to the loops as a function pointer.

    The compile happens on first use (:meth:`__wrapper_address__`) and is said on
    stderr when it takes long, as quadsim's own compiles are.

    Parameters
    ----------
    name : str
        The controller's name, for messages.
    law : numba dispatcher
        The user's ``@numba.njit`` function.
    """

    def __init__(self, name: str, law) -> None:
        # With NUMBA_DISABLE_JIT set, njit returns the Python function: the loops call it.
        compiled = hasattr(law, "compile") and hasattr(law, "overloads")
        if not compiled and not (numba.config.DISABLE_JIT and callable(law)):
            raise LawError(
                f"controller {name!r}: the law must be a numba function (@numba.njit), got {law!r}"
            )
        self.name = name
        self.law = law
        self._address = None
        self._lock = threading.Lock()

    def __wrapper_address__(self) -> int:
        with self._lock:
            if self._address is None:
                self._address = self._compile()
        return self._address

    @property
    def address(self) -> int:
        """What the loops take (:func:`law_at` in them): the compiled law's address, compiled
        on first use; without the JIT a key of this object."""
        if numba.config.DISABLE_JIT:
            _UNCOMPILED[id(self)] = self
            return id(self)
        return self.__wrapper_address__()

    def signature(self):
        return LAW_SIGNATURE

    def __call__(self, c):
        """The law of ``c``, called from Python (the loops uncompiled: NUMBA_DISABLE_JIT)."""
        return self.law(c)

    def _compile(self) -> int:
        started, printed = time.perf_counter(), []

        def say() -> None:
            printed.append(True)
            print(f"quadsim: compiling controller {self.name!r} ...", end="", file=sys.stderr,
                  flush=True)  # fmt: skip

        announce = threading.Timer(1.0, say)
        announce.daemon = True
        # quadsim's own laws are announced by quadsim._jit.notice, as its loops are.
        own = (getattr(getattr(self.law, "py_func", self.law), "__module__", "") or "").startswith(
            "quadsim."
        )
        if not own:
            announce.start()
        try:
            self.law.compile(LAW_SIGNATURE.args)
            result = self.law.overloads[LAW_SIGNATURE.args]
        except Exception as error:  # numba's typing errors are many classes and long
            first = (str(error).strip().splitlines() or [repr(error)])[0]
            raise LawError(
                f"controller {self.name!r}: its law does not compile for quadsim's "
                f"ControlInput -> ((U1, U2, U3, U4), memory of {layout.N_CONTROLLER_STATE} "
                f"floats): {first}"
            ) from None
        finally:
            announce.cancel()
            if printed:
                print(f" done in {time.perf_counter() - started:.1f} s", file=sys.stderr)
        if result.signature.return_type != LAW_SIGNATURE.return_type:
            raise LawError(
                f"controller {self.name!r}: its law returns {result.signature.return_type}, "
                f"not ((U1, U2, U3, U4), memory): four floats and "
                f"{layout.N_CONTROLLER_STATE} floats"
            )
        return result.library.get_pointer_to_function(result.fndesc.llvm_cfunc_wrapper_name)


#: The laws handed to uncompiled loops (NUMBA_DISABLE_JIT), by :attr:`CompiledLaw.address`.
_UNCOMPILED: dict[int, CompiledLaw] = {}


def law_at(address):
    """The law whose :attr:`CompiledLaw.address` is ``address``, as the loops call it: in
    compiled code a first-class function of :data:`LAW_TYPE` calling it through its
    pointer; uncompiled (NUMBA_DISABLE_JIT) the :class:`CompiledLaw` itself."""
    return _UNCOMPILED[address]


@intrinsic
def _function_at(typingctx, address):
    def codegen(context, builder, signature, args):
        # What numba's unboxing of a CompiledLaw makes: the C wrapper's address, no
        # Python object and no jit address (a call then goes through the C wrapper).
        function = cgutils.create_struct_proxy(LAW_TYPE)(context, builder)
        function.c_addr = builder.inttoptr(args[0], context.get_value_type(types.voidptr))
        return function._getvalue()

    return LAW_TYPE(address), codegen


@overload(law_at, inline="always")
def _law_at_compiled(address):
    def impl(address):
        return _function_at(address)

    return impl


@typeof_impl.register(CompiledLaw)
def _typeof_law(value, context):
    # For a law passed as an object (the DOP853 reference path calls control_update from
    # Python); numba's own rule builds the function type anew each time (55 us).
    return LAW_TYPE


@njit(cache=True)
def _no_law(c):
    nan = float("nan")
    return (nan, nan, nan, nan), c.memory


#: The law of every flight that flies no user controller.
NO_LAW = CompiledLaw("none", _no_law)
