"""Progress bars: on a terminal only, off with quiet; bars move by callbacks."""

from __future__ import annotations

import io

from cfmpc.progress import NO_PROGRESS, Progress


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bars_only_on_a_terminal_and_not_quiet():
    assert not Progress.for_cli(stream=io.StringIO()).enabled
    assert not Progress.for_cli(quiet=True, stream=Terminal()).enabled
    assert Progress.for_cli(stream=Terminal()).enabled
    pipe = io.StringIO()
    with Progress.for_cli(stream=pipe).bar("walk", 10) as bar:
        bar.advance(3)
        bar.goto(12)  # capped at the total
        assert not bar.enabled and bar.position == 10
    assert pipe.getvalue() == ""


def test_bar_draws_positions_callbacks_and_status():
    term = Terminal()
    progress = Progress.for_cli(stream=term)
    with progress.bar("walk", total=2.0, unit="s", decimals=2) as bar:
        tick = progress.sim_time(bar)
        tick(None, None, 0.5)
        tick(None, None, 2.0)
        assert bar.position == 2.0
    text = term.getvalue()
    assert "walk" in text and "2.00/2.00 s" in text and "100%" in text
    term2 = Terminal()
    with Progress.for_cli(stream=term2).bar("video", unit="frame") as bar:
        cb = bar.callback()
        for done in range(1, 6):
            cb(done, 5)
        bar.advance(0, status="done")
    assert "5/5" in term2.getvalue() and bar.total == 5


def test_no_progress_never_draws():
    bar = NO_PROGRESS.bar("x", 3)
    bar.advance()
    bar.close()
    assert not bar.enabled and bar.position == 1
