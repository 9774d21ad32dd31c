"""Progress of long work, shown on a terminal only.

One line, rewritten in place with a carriage return, on ``stream`` (stderr by
default) when that stream is a terminal; nothing at all otherwise, so that
``make bench > log`` or a CI log holds results, not hundreds of updates.
Every long-running entry point (CLIs, studies, benchmarks, the ROS runner)
uses this one class.
"""
from __future__ import annotations

import sys
import time


def is_terminal(stream) -> bool:
    return bool(getattr(stream, "isatty", lambda: False)())


class Progress:
    """``update(fraction, note="")`` redraws ``label [####....]  42% note  ETA``.

    ``fraction`` is 0..1; redraws are limited to 10 per second; ``close()``
    ends the line (also as a context manager).
    """

    def __init__(self, label: str, stream=None, eta: bool = True):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.enabled = is_terminal(self.stream)
        self.eta = eta
        self._t0 = time.monotonic()
        self._last = -1.0
        self._drawn = False

    def update(self, fraction: float, note: str = "") -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and fraction < 1.0:
            return
        self._last = now
        f = min(max(float(fraction), 0.0), 1.0)
        n = int(30 * f)
        text = f"{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * f:5.1f}%"
        if note:
            text += f"  {note}"
        el = now - self._t0
        if self.eta and 0.0 < f < 1.0 and el > 1.0:
            text += f"  ETA {el * (1.0 - f) / f:.0f} s"
        self.stream.write("\r" + text[:160].ljust(80))
        self.stream.flush()
        self._drawn = True

    def close(self) -> None:
        if self.enabled and self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
