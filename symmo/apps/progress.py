"""Progress bars where a user waits on many runs: sweeps and scene benches (tqdm, on stderr).

On a terminal the bar is redrawn in place, and the lines a run prints go above it
(:meth:`Bar.write`). Elsewhere (a CI log, a file) there is no bar to redraw: the lines are
printed as they come, and the bar's state once when it closes. ``SYMMO_PROGRESS=0`` silences
the bars, as it silences the compile progress (:mod:`symmo.codegen.progress`).
"""

from __future__ import annotations

import sys

from tqdm import tqdm

from symmo.codegen.progress import enabled


class Bar:
    """A bar of ``total`` steps named ``what``, on ``stream`` (default stderr), or nothing if silenced."""

    def __init__(self, what: str, total: int, stream=None, unit: str = "run"):
        stream = sys.stderr if stream is None else stream
        tty = bool(getattr(stream, "isatty", lambda: False)())
        self._stream, self._what, self._total = stream, what, total
        self._done, self._postfix, self._shown = 0, {}, enabled()
        self._bar = (
            tqdm(total=total, desc=what, unit=unit, file=stream, dynamic_ncols=True)
            if tty and self._shown
            else None
        )

    def set(self, done: int, **postfix) -> None:
        """Show ``done`` steps, and ``postfix`` (name=value) after the bar."""
        self._done, self._postfix = done, postfix
        if self._bar is None:
            return
        self._bar.n = done
        if postfix:
            self._bar.set_postfix(postfix, refresh=False)
        self._bar.refresh()

    def write(self, line: str) -> None:
        """Print ``line`` above the bar (or plainly, when silenced)."""
        if self._bar is None:
            print(line, file=self._stream, flush=True)
        else:
            self._bar.write(line, file=self._stream)

    def close(self) -> None:
        """End the bar (its last state stays on screen; elsewhere it is printed once)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None
        elif self._shown:
            extra = "".join(f", {k} {v}" for k, v in self._postfix.items())
            print(f"{self._what}: {self._done}/{self._total}{extra}", file=self._stream, flush=True)
            self._shown = False

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def sweep_bar(stream=None):
    """A :class:`~symmo.apps.sweep.SweepProgress` callback drawing one bar for the whole sweep."""
    state: dict = {}

    def show(p) -> None:
        bar = state.get("bar")
        if bar is None:
            bar = state["bar"] = Bar("sweep", p.total, stream)
        bar.set(p.done, failed=p.failed, skipped=p.skipped)
        if p.done >= p.total:
            bar.close()

    return show
