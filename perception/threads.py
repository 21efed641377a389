"""Thread counts held while a computation runs (:class:`ThreadLimits`), for the trainee's rounds
and AP passes: torch's and numpy BLAS's pools, set on entry and restored on exit."""
from __future__ import annotations

import threadpoolctl
import torch


class ThreadLimits:
    """torch's and numpy BLAS's thread counts set while inside (re-entrant) and restored on exit.

    threadpoolctl's own ``threadpool_limits`` context rescans the loaded libraries on each entry
    (≈ 1.9 ms here, longer than a training round), so the BLAS libraries are found once, on
    construction, and only their ``set_num_threads`` is called per entry, and only when the count
    differs (≈ 10 µs for an entry and exit that change both)."""

    def __init__(self, torch_threads: int | None, blas_threads: int | None):
        self.torch_threads = torch_threads
        self._blas = [] if blas_threads is None else [
            lib for lib in threadpoolctl.ThreadpoolController().lib_controllers if lib.user_api == "blas"]
        self.blas_threads = blas_threads
        self._depth = 0
        self._saved: tuple = ()

    def __enter__(self) -> "ThreadLimits":
        self._depth += 1
        if self._depth == 1:
            torch_old = torch.get_num_threads() if self.torch_threads is not None else None
            if torch_old is not None and torch_old != self.torch_threads:
                torch.set_num_threads(self.torch_threads)
            blas_old = [lib.get_num_threads() for lib in self._blas]
            for lib, old in zip(self._blas, blas_old):
                if old != self.blas_threads:
                    lib.set_num_threads(self.blas_threads)
            self._saved = (torch_old, blas_old)
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0:
            torch_old, blas_old = self._saved
            if torch_old is not None and torch_old != self.torch_threads:
                torch.set_num_threads(torch_old)
            for lib, old in zip(self._blas, blas_old):
                if old != self.blas_threads:
                    lib.set_num_threads(old)
