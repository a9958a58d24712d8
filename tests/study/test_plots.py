"""Plots draw on figures of their own: the process's matplotlib backend and pyplot state are left alone."""

from __future__ import annotations

import matplotlib
from matplotlib.figure import Figure

from jaxss.study import plot_error_time, plot_tradeoff


def _row(h, method, spp, ssim, secs, **params):
    run = {"scene": "fence", "width": 8, "height": 8, "method": method, "spp": spp, **params}
    return {"hash": h, "run": run, "ssim": ssim, "run_seconds": secs, "rays_per_pixel": float(spp or 2),
            "rays": {"primary": 64, "total": 64}, "status": []}  # fmt: skip


def test_plots_leave_the_backend_and_pyplot_alone(tmp_path):
    import matplotlib.pyplot as plt

    was = matplotlib.get_backend()
    matplotlib.use("svg")  # a backend of the caller's choosing, as a notebook has its own
    backend, before = matplotlib.get_backend(), plt.get_fignums()
    rows = [_row("g1", "grid", 1, 0.9, 0.01), _row("g4", "grid", 4, 0.97, 0.03), _row("s", "sas", None, 0.96, 0.015)]
    rows[-1]["run"].update(variant="both", tau=0.1)
    for plot, name in ((plot_error_time, "fronts.png"), (plot_tradeoff, "tradeoff.png")):
        fig = plot(rows, "fence 8x8", tmp_path / name)
        assert isinstance(fig, Figure) and (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert isinstance(plot(rows, "fence 8x8"), Figure)  # returned, not left open in pyplot
    try:
        assert matplotlib.get_backend() == backend and plt.get_fignums() == before
    finally:
        matplotlib.use(was)
