"""One progress display for every long piece of work: sweeps, the demo, references, curves, budget searches.

On a terminal (or in a notebook) it is a `tqdm` bar with the time so far and the time left; where the output
is a file or a pipe (a log, CI) it writes one plain line per step instead, so a log reads as a list of steps
rather than one line of carriage returns (``DESC [done/total] note (seconds so far)``). ``enabled=False`` shows
nothing.
"""

from __future__ import annotations

import sys
import time


def _in_notebook() -> bool:
    shell = sys.modules.get("IPython")
    try:
        ip = shell.get_ipython() if shell is not None else None
    except Exception:  # an IPython that is not running
        return False
    return ip is not None and type(ip).__name__ == "ZMQInteractiveShell"


class Progress:
    """A progress display of `total` steps (None: unknown), labelled `desc`.

    Use it as a context manager (it closes itself), `step` it, and `note` what each step is doing.

    Args:
        desc: what the work is ("sweep paper", "reference").
        total: the number of steps, or None.
        unit: what a step is ("run", "spp").
        enabled: False shows nothing.
        stream: where to write (default stderr).
        initial: steps already done (a resumed sweep).
        bar: True a tqdm bar, False plain lines, None: a bar on a terminal or in a notebook, lines elsewhere.
    """

    def __init__(self, desc: str, total=None, unit="step", enabled=True, stream=None, initial=0, bar=None):
        self.desc, self.total, self.unit, self.enabled = desc, total, unit, enabled
        self.stream = stream if stream is not None else sys.stderr
        self.done, self.t0, self._bar = initial, time.perf_counter(), None
        if bar is None:
            bar = _in_notebook() or bool(getattr(self.stream, "isatty", lambda: False)())
        if enabled and bar:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc=desc, unit=unit, initial=initial, file=self.stream, leave=True)

    def step(self, n: int = 1, note: str | None = None) -> None:
        """`n` more steps done; `note` says what the last one was (shown beside the bar, or on its line).

        Args:
            n: steps done since the last call (0: only a new note).
            note: the step's description.
        """
        self.done += n
        if not self.enabled:
            return
        if self._bar is not None:
            if note is not None:
                self._bar.set_postfix_str(note, refresh=False)
            self._bar.update(n) if n else self._bar.refresh()
            return
        of = f"/{self.total}" if self.total is not None else ""
        text = f" {note}" if note else ""
        self.stream.write(f"{self.desc} [{self.done}{of}]{text} ({time.perf_counter() - self.t0:.0f} s)\n")
        self.stream.flush()

    def write(self, line: str) -> None:
        """A message of its own, above the bar (or as a line).

        Args:
            line: the text.
        """
        if not self.enabled:
            return
        if self._bar is not None:
            self._bar.write(line, file=self.stream)
        else:
            self.stream.write(line + "\n")
            self.stream.flush()

    def close(self) -> None:
        """End the display (a bar stays on screen)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def samples_progress(desc: str, enabled: bool = True):
    """A ``progress(done, total)`` callback (what `jaxss.render.render_samples` calls) on a `Progress`.

    Args:
        desc: what is rendered ("reference bunny 256x256").
        enabled: False shows nothing.

    Returns:
        (callback, close): call ``close()`` when the rendering is over.
    """
    state: dict = {}

    def callback(done: int, total: int) -> None:
        if "p" not in state:
            state["p"] = Progress(desc, total=total, unit="spp", enabled=enabled)
        p = state["p"]
        p.step(done - p.done)

    def close() -> None:
        if "p" in state:
            state["p"].close()

    return callback, close
