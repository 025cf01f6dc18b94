"""Compiled kernels of the 500 Hz control cycle (numba), beside the tested Python reference.

- :mod:`.jit` the decorator, the cache and :func:`warm_up` (call it at start-up, before
  arming: it compiles or loads every kernel of the stack, then forbids compiling in flight);
- :mod:`.layout` the flat arrays' layout and :func:`~.layout.pack_params`;
- :mod:`.laws`, :mod:`.alloc`, :mod:`.cycle` the laws, the allocation and one cycle.

:class:`flightstack.control.kernel_controller.KernelController` is the object around them,
with the interface of :class:`flightstack.control.VehicleController` (the reference).
"""

from ...core.jit import is_warm, warm_up

__all__ = ["is_warm", "warm_up"]
