"""The one progress display: a tqdm bar on a terminal, a plain line per step in a log, nothing when off."""

from __future__ import annotations

import io

from jaxss.io import Progress, samples_progress


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_log_gets_one_plain_line_per_step_and_no_carriage_return():
    out = io.StringIO()
    with Progress("sweep paper", total=3, unit="run", stream=out, initial=1) as p:
        p.step(note="fence grid 1 spp")
        p.write("jaxss: warning: a status bit")
        p.step(note="fence grid 4 spp")
    lines = out.getvalue().splitlines()
    assert "\r" not in out.getvalue() and len(lines) == 3
    assert lines[0].startswith("sweep paper [2/3] fence grid 1 spp (") and lines[0].endswith(" s)")
    assert lines[1] == "jaxss: warning: a status bit" and lines[2].startswith("sweep paper [3/3] fence grid 4 spp")


def test_a_terminal_gets_a_tqdm_bar_and_off_shows_nothing():
    term = _Terminal()
    with Progress("reference", total=4, unit="spp", stream=term) as p:
        for _ in range(4):
            p.step()
    text = term.getvalue()
    assert "\r" in text and "reference" in text and "4/4" in text  # tqdm redraws its bar in place
    quiet = io.StringIO()
    with Progress("x", total=2, stream=quiet, enabled=False) as p:
        p.step(note="n")
        p.write("w")
    assert quiet.getvalue() == "" and p.done == 1


def test_render_sample_callbacks_advance_by_what_was_done(capsys):
    callback, close = samples_progress("reference fence 32x32")
    for done in (4, 8, 12, 16):
        callback(done, 16)
    close()
    steps = [line for line in capsys.readouterr().err.splitlines() if line.startswith("reference fence")]
    assert [s.split(" (")[0] for s in steps] == [f"reference fence 32x32 [{d}/16]" for d in (4, 8, 12, 16)]
