"""A law's state and parameters: two float64 arrays laid out by name (fcu.core.kernel's
layouts), which only the law reads and writes, and which FlightCore hands it views of its
own buffers to adopt (``KernelLaw.bind``), so that a whole control period is one compiled
call on the laws' own state."""

from __future__ import annotations

import numpy as np

from contract.jitcache import lazy_module

kernel = lazy_module("fcu.core.kernel")


class KernelLaw:
    """Base of the law classes whose arithmetic is fcu.core.kernel's. ``_s`` (the state, laid
    out by ``state_layout``) and ``_p`` (the parameters, ``param_layout``) are the law's
    own: it builds them with kernel.pack and reads them by name; others ask it by name
    (``state_slots``, ``param_slots``, the ``Slot`` attributes)."""

    state_layout = None
    param_layout = None

    def _own_blocks(self, state_layout, param_layout) -> None:
        self.state_layout, self.param_layout = state_layout, param_layout
        self._s = np.zeros(state_layout.size)
        self._p = np.zeros(param_layout.size)

    def bind(self, state: np.ndarray, params: np.ndarray) -> None:
        """Adopt ``state`` and ``params`` (views of FlightCore's buffers, of the layouts'
        sizes) as this law's arrays, its present values copied in."""
        if state.shape != self._s.shape or params.shape != self._p.shape:
            raise ValueError(f"{type(self).__name__}.bind: blocks of {self._s.shape} and {self._p.shape}, "
                             f"got {state.shape} and {params.shape}")
        state[:] = self._s
        params[:] = self._p
        self._s, self._p = state, params

    def state_slots(self, name: str) -> np.ndarray:
        """The state field ``name`` (a view: it follows the law)."""
        return self._s[kernel().span(self.state_layout, name)]

    def param_slots(self, name: str) -> np.ndarray:
        """The parameter field ``name`` (a view: it follows the law)."""
        return self._p[kernel().span(self.param_layout, name)]


class Slot:
    """A one-slot state field of a KernelLaw as an attribute: a float, or a bool
    (``flag=True``, stored as 1.0 or 0.0); read-only with ``writable=False``."""

    def __init__(self, name: str, *, flag: bool = False, writable: bool = True, doc: str | None = None) -> None:
        self.name, self.flag, self.writable = name, flag, writable
        self.__doc__ = doc

    def __get__(self, law, owner=None):
        if law is None:
            return self
        v = law._s[getattr(law.state_layout, self.name)]
        return bool(v) if self.flag else float(v)

    def __set__(self, law, value) -> None:
        if not self.writable:
            raise AttributeError(f"{type(law).__name__}.{self.name} is not settable")
        law._s[getattr(law.state_layout, self.name)] = (1.0 if value else 0.0) if self.flag else value


class Slots:
    """A state field of several slots of a KernelLaw as an attribute: a view of the state."""

    def __init__(self, name: str, doc: str | None = None) -> None:
        self.name = name
        self.__doc__ = doc

    def __get__(self, law, owner=None):
        if law is None:
            return self
        return law.state_slots(self.name)
