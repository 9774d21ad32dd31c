"""Memory the planner reuses from plan to plan instead of fresh pages.

Why: on these virtual machines the first touch of a fresh page costs 4–15 µs
(a minor fault), more than the arithmetic done on it.  A 3PUS plan of the
fast circle makes ~3.6 MB of step times and directions and ~1 MB of scratch:
~1000 faults, 4–15 ms, against ~17 ms of work.  glibc returns the freed
pages to the system once a plan is dropped (the heap's top is trimmed), so the
next plan faults them in again.

``BufferPool.take()`` hands out a (float64, int8) pair that nothing else
references any more (a plan that is still alive keeps its arrays: they are
the pair or views of it, and references are counted); a pair the kernel had
to make itself is ``adopt``-ed for the next plan.  ``scratch(name, n, dtype)`` is per-thread memory that never leaves
the planner.  The pool keeps at most ``keep`` pairs (a few MB).
"""
from __future__ import annotations

import sys
import threading

import numpy as np


class BufferPool:
    """Output arrays of the crossing kernel (step times, directions), reused once unreferenced."""

    def __init__(self, keep: int = 8):
        self._lock = threading.Lock()
        self._pairs: list = []
        self._keep = keep
        self._local = threading.local()

    def take(self):
        """(times, dirs): whole-length views of a free pair (referenced by nothing but this pool), or None.

        The views are made under the lock, so no other thread can take the pair while they live.
        """
        with self._lock:
            for pair in self._pairs:
                # references: the pool's tuple, and getrefcount's argument; a live view adds one
                if sys.getrefcount(pair[0]) <= 2 and sys.getrefcount(pair[1]) <= 2:
                    return pair[0][:], pair[1][:]
            return None

    def adopt(self, times: np.ndarray, dirs: np.ndarray) -> None:
        """Keep a pair the kernel had to allocate (none was free, or too short) for later plans."""
        with self._lock:
            self._pairs.append((times, dirs))
            if len(self._pairs) > self._keep:
                self._pairs.pop(0)

    def scratch(self, name: str, n: int, dtype=np.float64) -> np.ndarray:
        """A per-thread array of at least n entries (its first n returned); its contents are not kept."""
        have = getattr(self._local, name, None)
        if have is None or have.size < n or have.dtype != dtype:
            have = np.empty(max(n, 1), dtype)
            setattr(self._local, name, have)
        return have[:n]


POOL = BufferPool()
