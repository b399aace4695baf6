"""How the compiled kernels (PID law, engine, simulated plant) are compiled.

:func:`kernel` is ``numba.njit(cache=True)`` without numba's runtime (NRT, the private
``_nrt=False`` flag). Every kernel here works in place on arrays its caller owns and
allocates nothing, and with the runtime numba wraps each call that passes arrays in
atomic ``NRT_incref`` / ``NRT_decref`` pairs: in the engine's compiled virtual-time loop
that was ~100 ns of a ~500 ns sample. A kernel that allocates fails to compile without
the runtime, so the flag cannot hide a leak.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

from numba import njit

F = TypeVar("F", bound=Callable[..., Any])

NO_RUNTIME: dict[str, Any] = {"_nrt": False}


def kernel(*, fastmath: bool | set[str] = False) -> Callable[[F], F]:
    """Decorator: compile ``fn`` as a cached, runtime-free numba kernel."""

    def compile_kernel(fn: F) -> F:
        return cast(F, njit(cache=True, fastmath=fastmath, **NO_RUNTIME)(fn))

    return compile_kernel
