"""A small text progress bar for long runs (no dependency on tqdm).

On a terminal it redraws one line with ``\\r``; otherwise (CI logs, files) it prints a plain line
at every tenth of the work, so that logs stay short.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["ProgressBar"]


def _clock(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class ProgressBar:
    """Count finished items and show ``done/total``, failures, elapsed time and an ETA.

    Parameters
    ----------
    total : int
        Number of items.
    desc : str
        Label printed before the bar.
    stream : text stream, optional
        Where to write (default: ``sys.stderr``).
    enabled : bool
        False: write nothing.
    width : int
        Characters of the bar itself.
    """

    def __init__(
        self,
        total: int,
        desc: str = "",
        *,
        stream: TextIO | None = None,
        enabled: bool = True,
        width: int = 30,
    ) -> None:
        self.total = max(int(total), 0)
        self.desc = desc
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.width = width
        self.done = 0
        self.failed = 0
        self._t0 = time.monotonic()
        isatty = getattr(self.stream, "isatty", None)
        self._tty = bool(isatty()) if callable(isatty) else False
        self._last_tenth = -1
        if self.total:
            self._draw()

    def update(self, n: int = 1, *, failed: int = 0) -> None:
        """Record ``n`` more finished items, ``failed`` of them failed."""
        self.done = min(self.done + n, self.total)
        self.failed += failed
        self._draw()

    def _line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        fill = round(frac * self.width)
        elapsed = time.monotonic() - self._t0
        eta = elapsed / self.done * (self.total - self.done) if self.done else float("nan")
        eta_s = _clock(eta) if self.done else "?"
        fail = f", {self.failed} failed" if self.failed else ""
        bar = "#" * fill + "." * (self.width - fill)
        return (
            f"{self.desc} [{bar}] {self.done}/{self.total} ({100 * frac:3.0f}%{fail}) "
            f"elapsed {_clock(elapsed)} eta {eta_s}"
        )

    def _draw(self) -> None:
        if not self.enabled:
            return
        if self._tty:
            self.stream.write("\r" + self._line())
            self.stream.flush()
            return
        tenth = (10 * self.done) // self.total if self.total else 10
        if tenth != self._last_tenth:
            self._last_tenth = tenth
            self.stream.write(self._line() + "\n")
            self.stream.flush()

    def close(self) -> None:
        """End the bar's line (terminal only)."""
        if self.enabled and self._tty:
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
