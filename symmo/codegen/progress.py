"""What a compile that makes the user wait says on stderr: what it builds and how far it got.

A batch of compiler runs (:func:`symmo.codegen.compiled.compile_batch`) that is still running
after :data:`QUIET_S` seconds prints one line then, one line per finished library at most
every :data:`EVERY_S` seconds, and a last line with its total::

    symmo: compiling 6 libraries of s68f9ebc16ea (newton, merit, first_order, ...): 0/6 done
    symmo: compiling 6 libraries of s68f9ebc16ea (newton, merit, first_order, ...): 2/6 done, 6 s
    symmo: compiled 6 libraries of s68f9ebc16ea (newton, merit, first_order, ...) in 12.3 s

Short compiles say nothing. ``SYMMO_PROGRESS=0`` silences every line (logs of batch jobs).
"""

from __future__ import annotations

import os
import sys
import threading
import time

#: Seconds a batch runs before it says anything.
QUIET_S = 1.0
#: Seconds between two progress lines of one batch (its last line always comes).
EVERY_S = 5.0


def enabled() -> bool:
    """Whether progress lines are printed (``SYMMO_PROGRESS`` is not "0")."""
    return os.environ.get("SYMMO_PROGRESS", "1").strip() != "0"


def describe(names: list[str]) -> str:
    """``"N libraries of <structure> (<roles>)"`` from the libraries' names (``s<key>_g<i>_<role>``)."""
    structures = sorted({n.split("_", 1)[0] for n in names if n.startswith("s") and "_g" in n})
    roles = []
    for name in names:
        parts = name.split("_", 2)
        role = parts[2] if len(parts) == 3 and parts[1].startswith("g") else name
        role = role.split("_")[0] if role.split("_")[0] in ("newton", "hessian") else role
        if role not in roles:
            roles.append(role)
    shown = ", ".join(roles[:3]) + (", ..." if len(roles) > 3 else "")
    where = f" of {', '.join(structures)}" if structures else ""
    return f"{len(names)} {'library' if len(names) == 1 else 'libraries'}{where} ({shown})"


class CompileProgress:
    """Counts finished compiler runs of one batch and prints the lines of the module doc.

    Args:
        what: what the batch builds (:func:`describe`).
        total: how many compiler runs it has.
        stream: where the lines go (default: stderr).
    """

    def __init__(self, what: str, total: int, stream=None):
        self.what, self.total, self.done = what, total, 0
        self.stream = stream
        self.start = self.last = time.perf_counter()
        self.spoke = False
        self._lock = threading.Lock()
        self._timer = threading.Timer(QUIET_S, self._announce)
        self._timer.daemon = True
        if enabled():
            self._timer.start()

    def _announce(self) -> None:
        with self._lock:
            if not self.spoke and self.done < self.total:
                self._say(f"compiling {self.what}: {self.done}/{self.total} done")
                self.spoke, self.last = True, time.perf_counter()

    def _say(self, line: str) -> None:
        print(f"symmo: {line}", file=self.stream or sys.stderr, flush=True)

    def finished_one(self) -> None:
        """One compiler run has finished (thread-safe)."""
        with self._lock:
            self.done += 1
            now = time.perf_counter()
            due = now - self.start >= QUIET_S and (not self.spoke or now - self.last >= EVERY_S)
            if due and self.done < self.total and enabled():
                self._say(f"compiling {self.what}: {self.done}/{self.total} done, {now - self.start:.0f} s")
                self.spoke, self.last = True, now

    def close(self) -> None:
        """The batch has ended: its total, if it took long enough to be worth a line."""
        self._timer.cancel()
        elapsed = time.perf_counter() - self.start
        if elapsed >= QUIET_S and enabled():
            self._say(f"compiled {self.what} in {elapsed:.1f} s")
