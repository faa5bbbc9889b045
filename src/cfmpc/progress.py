"""Progress bars for long jobs (tqdm on stderr), handed to the jobs as callbacks.

A job never draws anything itself: it takes a :class:`Progress` (or a plain callback made from
one) and reports how far it is; whether a bar appears is decided by whoever made the
:class:`Progress` (the command line: on when stderr is a terminal and ``--quiet`` is not
given). Usage, e.g. for a future `cfmpc robustness`::

    progress = Progress.for_cli(quiet=args.quiet)
    with progress.bar("pushes", total=len(cases), unit="run") as bar:
        for case in cases:
            run(case)
            bar.advance(status=f"fell {n_fell}")

:meth:`Progress.sim_time` is a simulation tick callback ``(model, data, t)`` that moves a bar
along simulated time. This module imports nothing from cfmpc.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any, TextIO

__all__ = ["Bar", "Progress", "NO_PROGRESS"]


class Bar:
    """One bar: :meth:`advance` by steps or :meth:`goto` a position; :meth:`close` at the end.
    A disabled bar does nothing."""

    def __init__(self, bar: Any = None, total: float | None = None) -> None:
        self._bar = bar
        self.total = total
        self.position: float = 0  # an int while moved by ints (tqdm shows it so)

    @property
    def enabled(self) -> bool:
        """Whether anything is drawn."""
        return self._bar is not None

    def advance(self, n: float = 1.0, status: str | None = None) -> None:
        """Move on by n units; status: short text shown after the bar."""
        self.goto(self.position + n, status)

    def goto(self, position: float, status: str | None = None) -> None:
        """Move to an absolute position (units of the total)."""
        if self.total is not None:
            position = min(position, self.total)
        step = position - self.position
        self.position = position
        if self._bar is None:
            return
        if status is not None:
            self._bar.set_postfix_str(status, refresh=False)
        if step > 0:
            self._bar.update(step)

    def set_total(self, total: float) -> None:
        """Set the total once it is known."""
        self.total = total
        if self._bar is not None and self._bar.total != total:
            self._bar.total = total
            self._bar.refresh()

    def callback(self) -> Callable[[int, int], None]:
        """A ``(done, total)`` callback that moves this bar to ``done`` of ``total``."""

        def update(done: int, total: int) -> None:
            if total != self.total:
                self.set_total(total)
            self.goto(done)

        return update

    def close(self) -> None:
        """Finish the bar (idempotent)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Progress:
    """Makes :class:`Bar` objects; enabled: draw them (on ``stream``, default stderr)."""

    def __init__(self, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.enabled = bool(enabled)
        self.stream = stream

    @classmethod
    def for_cli(cls, quiet: bool = False, stream: TextIO | None = None) -> Progress:
        """On when ``stream`` (default stderr) is a terminal and not ``quiet``."""
        s = stream if stream is not None else sys.stderr
        tty = bool(getattr(s, "isatty", lambda: False)())
        return cls(enabled=tty and not quiet, stream=s)

    def bar(self, desc: str, total: float | None = None, unit: str = "it",
            *, decimals: int = 0) -> Bar:
        """A bar named desc over total units (None: unknown total); decimals: digits shown
        for fractional positions (e.g. simulated seconds)."""
        if not self.enabled:
            return Bar(None, total)
        from tqdm import tqdm

        fmt = None
        if decimals:
            fmt = (f"{{desc}}: {{percentage:3.0f}}%|{{bar}}| {{n:.{decimals}f}}/"
                   f"{{total:.{decimals}f}} {{unit}} [{{elapsed}}<{{remaining}}{{postfix}}]")
        bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream or sys.stderr,
                   dynamic_ncols=True, leave=True, bar_format=fmt)
        return Bar(bar, total)

    def sim_time(self, bar: Bar) -> Callable[[Any, Any, float], None]:
        """A simulation tick callback ``(model, data, t)`` moving ``bar`` to t (s)."""
        return lambda model, data, t: bar.goto(float(t))


#: A Progress that never draws.
NO_PROGRESS = Progress(enabled=False)
