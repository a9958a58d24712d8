"""SAS as a method of the registry: its keyword protocol and the hooks studies, reports and the command line call.

The registry (`jaxss.sampling.METHODS`) takes parameters as keywords; SAS takes one `SASSetting`. These functions
make the record from the keywords and say, for SAS, what a `jaxss.sampling.Method` asks of a method: how a
setting is labelled and drawn, which parameters decide its image, which settings a report leads with, how a
config's run drops what plays no part, where its quality numbers come from (the sample cache) and how a budget
picks its threshold.
"""

from __future__ import annotations

from collections.abc import Callable

from jaxss.render import Prepared, RenderResult
from jaxss.sampling._params import ParamError
from jaxss.sampling.sas._budget import budget_threshold, budget_threshold_time
from jaxss.sampling.sas._cache import SampleCache
from jaxss.sampling.sas._config import VARIANTS, SASConfig
from jaxss.sampling.sas._frame import render_sas, sas_frames
from jaxss.sampling.sas._setting import SASSetting
from jaxss.trace import status_names

# The parameters a label names itself (the rest appear in its bracket where off their defaults).
NAMED = ("variant", "tau", "measure", "seed")
# The settings a report's summary leads with: the paper's default, then the defaults beyond it where rows hold them.
HIGHLIGHTS = (
    ("SAS both (the paper)", {"variant": "both"}),
    ("SAS footprint", {"variant": "footprint"}),
    ("SAS both, 2 levels", {"variant": "both", "levels": 2}),
    ("SAS footprint, 2 levels", {"variant": "footprint", "levels": 2}),
    ("SAS coverage, 2 levels", {"variant": "coverage", "levels": 2}),
    ("SAS features_coverage, 2 levels", {"variant": "features_coverage", "levels": 2}),
    ("SAS coverage_shadows, 2 levels", {"variant": "coverage_shadows", "levels": 2}),
)


def render(prep: Prepared, repeats: int = 5, **params) -> RenderResult:
    """`render_sas` with its setting's parameters as keywords (the registry's protocol)."""
    return render_sas(prep, SASSetting.parse(params), repeats)


def frames(prep: Prepared, **params) -> Callable[[], object]:
    """`sas_frames` with its setting's parameters as keywords (the registry's protocol)."""
    return sas_frames(prep, SASSetting.parse(params))


def label(run: dict, extras: str) -> str:
    """``SAS both tau=0.1``; without the colour test (``tau`` None) no threshold; a measure other than
    ``max_channel`` in parentheses; `extras` (the other parameters off their defaults) after."""
    if run.get("tau") is None:  # a variant without the colour test: the threshold plays no part
        return f"SAS {run['variant']}" + extras
    measure = run.get("measure", "max_channel")
    return f"SAS {run['variant']} tau={run['tau']:g}" + (f" ({measure})" if measure != "max_channel" else "") + extras


def series(run: dict, extras: str) -> str:
    """The curve of a setting: its variant and measure, and `extras`; thresholds run along it."""
    measure = run.get("measure") or "max_channel"
    return f"SAS {run['variant']}" + (f" ({measure})" if measure != "max_channel" else "") + extras


def canonical(params: dict) -> dict:
    """The parameters as the setting holds them: tau resolved to the measure's default where None."""
    s = SASSetting.parse(params)
    return {k: getattr(s, k) for k in params}


def uses(run: dict, test: str) -> bool:
    """Whether a run's tests (or its variant's) include `test`."""
    tests = run.get("tests") or VARIANTS.get(run.get("variant", "both"), ("color",))
    return test in tests


def expand_run(run: dict, fixed: dict) -> dict:
    """A config's SAS run made canonical: its variant and measure filled in, and a threshold of a test the
    variant does not run dropped, so that a setting whose parameter plays no part runs once.

    Args:
        run: the run record (the config's values of the swept parameters).
        fixed: the config's fixed table after its smoke overrides (its ``measure``).
    """
    from jaxss.sampling.sas._setting import SAS_PARAMS

    default = {p.name: p.default for p in SAS_PARAMS}
    run.setdefault("variant", default["variant"])
    run.setdefault("measure", fixed.get("measure", default["measure"]))
    if "tau" in run and not uses(run, "color"):
        run["tau"] = None  # the threshold does nothing here: one run, not one per tau
        run.pop("measure")
    if "footprint" in run and not uses(run, "footprint"):
        run.pop("footprint")  # likewise the footprint threshold without the footprint test
    return run


def quality(prep: Prepared, params: dict, cache: dict) -> tuple[RenderResult, dict]:
    """The image and flags of a setting blended from the scene's `SampleCache` (built once per jitter, seed and
    levels, kept in `cache`), and what the row records of it; a study checks them bit-equal to the real run's."""
    setting = SASSetting.parse(params)
    seed = setting.seed if setting.jitter else 0  # without jitter the seed moves no sample: one cache serves all
    key = ("sas", "samples", setting.jitter, seed, setting.levels)
    if key not in cache:
        cache[key] = SampleCache(prep, SASConfig(jitter=setting.jitter, seed=seed, levels=setting.levels))
    samples = cache[key]
    extra = {
        "quality_from": "sample_cache",  # bit-equal to the real run's image and flags (else the study stops)
        "cache_build_seconds": samples.build_seconds,
        "cache_status": status_names(samples.status),
    }
    return samples.render(setting), extra


# The parameters a budget chooses (given with a budget, they are an error).
BUDGET_PICKS = ("tau",)


def budget(
    prep: Prepared, params: dict, rays_per_pixel: float | None = None, time_per_frame: float | None = None, repeats=1
) -> tuple[dict, dict]:
    """The smallest threshold within a budget of camera rays per pixel (no tracing) or of seconds per frame (real
    timed runs), and the record of the search.

    Args:
        prep: the prepared scene.
        params: the setting's other parameters (its tau is what the budget picks).
        rays_per_pixel: the ray budget, or None.
        time_per_frame: the time budget in seconds, or None.
        repeats: timed frames of each real run of the time search.

    Returns:
        (params with the chosen ``tau``, the budget record).

    Raises:
        ParamError: the budget is below what the variant needs at any threshold (named ``rays_per_pixel`` or
            ``time_per_frame``).
    """
    setting = SASSetting.parse(params)
    if rays_per_pixel is not None:
        rb = budget_threshold(prep, rays_per_pixel, setting)
        if not rb.reachable:
            raise ParamError(
                "rays_per_pixel",
                f"{rays_per_pixel} is below what the {setting.variant} variant needs at any threshold ({rb.floor:.3f})",
            )
        # rays_per_pixel: what the chosen threshold traces; rays_per_pixel_budget: what was asked for
        record = {"rays_per_pixel_budget": rays_per_pixel, **rb._asdict()}
        record["status"] = status_names(rb.status)
        return {**params, "tau": rb.tau}, record
    tb = budget_threshold_time(prep, time_per_frame, setting, repeats=max(repeats, 1), progress=True)
    if not tb.reachable:
        raise ParamError(
            "time_per_frame",
            f"{time_per_frame} s is below what the {setting.variant} variant takes at any threshold "
            f"({tb.seconds:.3f} s per frame here)",
        )
    record = {"seconds_per_frame": time_per_frame, **{k: v for k, v in tb._asdict().items() if k != "runs"}}
    record["status"] = status_names(tb.status)
    record["calibration_runs"] = [list(r) for r in tb.runs]  # every real run: [tau, blocks, seconds]
    return {**params, "tau": tb.tau}, record
