"""The entry points of the Python API that stand for a whole command: verify and run a campaign.

``odin_cosim.verify(...)`` and ``odin_cosim.run_campaign(...)`` do what
``odin-cosim verify`` and ``odin-cosim campaign`` do and return the results
those commands write (``result.to_dict()`` is ``verification.json``,
``result.json_document()`` is ``campaign.json``); writing the HTML reports is
left to the caller (:mod:`odin_cosim.cli.verify`, :mod:`odin_cosim.cli.campaign`).
"""

from __future__ import annotations

import tempfile
from collections.abc import Mapping
from pathlib import Path

__all__ = ["verify", "run_campaign"]


def _requirements(value):
    from odin_cosim.scenario import Requirements
    from odin_cosim.verify.verification import load_requirements

    if value is None or isinstance(value, Requirements):
        return value if value is not None else Requirements()
    if isinstance(value, Mapping):
        return Requirements.from_dict(dict(value))
    return load_requirements(Path(value))


def _controller(value) -> tuple[dict, str | None]:
    from odin_cosim.verify.verification import load_config

    if value is None:
        return {}, None
    if isinstance(value, Mapping):
        return dict(value), None
    return load_config(Path(value))


def verify(
    *,
    controller=None,
    requirements=None,
    vehicle: str | None = None,
    profile: str = "quick",
    max_examples: int | None = None,
    seed: int = 0,
    out=None,
    progress: bool = False,
):
    """Search for scenarios that falsify the properties, as ``odin-cosim verify`` does.

    Parameters
    ----------
    controller : Mapping or path, optional
        A ``[controller]`` table (dict), or a ``--config`` TOML file (which may
        also pin ``vehicle``); default: our controller's defaults.
    requirements : Requirements, Mapping or path, optional
        What runs are judged against: an object, a ``[requirements]`` table or
        a ``--requirements`` file; default: the defaults.
    vehicle : {"paper", "hydro"}, optional
        Draw examples on this plant preset only (default: both).
    profile : {"quick", "thorough"}
    max_examples : int, optional
        Examples per property (default: the profile's).
    seed : int
        Seed of the search: the same seed gives the same examples.
    out : path, optional
        Where the counterexample files go (``OUT/counterexamples/``); default:
        a new temporary folder.
    progress : bool
        Show a progress bar.

    Returns
    -------
    odin_cosim.verify.verification.VerificationResult
        ``.all_held``, ``.search`` (verdicts, counterexamples, replays),
        ``.linear``; ``.to_dict()`` is ``verification.json``.
    """
    from odin_cosim.verify.verification import run_verification

    table, pinned = _controller(controller)
    out_dir = Path(out) if out is not None else Path(tempfile.mkdtemp(prefix="odin-cosim-verify-"))
    return run_verification(
        controller=table, vehicle=vehicle or pinned, profile=profile, max_examples=max_examples, seed=seed,
        out_dir=out_dir, progress=progress, requirements=_requirements(requirements),
    )


def run_campaign(campaign, *, out, runs: int | None = None, workers: int | None = None,
                 scheduler: str | None = None, security=None, resume: bool = False, progress: bool = False):
    """Run (or resume) a campaign into ``out/campaign.db`` and judge it, as ``odin-cosim campaign`` does.

    Parameters
    ----------
    campaign : path or CampaignSpec
        A campaign ``.toml`` file or a loaded spec.
    out : path
        The output folder (the SQLite store goes there).
    runs : int, optional
        Scenarios per configuration (overrides the file).
    workers, scheduler, security, resume, progress
        As in :func:`odin_cosim.verify.campaign.runner.run_campaign`.

    Returns
    -------
    odin_cosim.verify.campaign.runner.CampaignResult
        ``.verdict``, ``.accepted``, ``.rows``, ``.doc``; ``.json_document()`` is ``campaign.json``.
    """
    from odin_cosim.verify.campaign.runner import run_campaign as _run
    from odin_cosim.verify.campaign.spec import CampaignSpec, load_campaign

    spec = campaign if isinstance(campaign, CampaignSpec) else load_campaign(campaign)
    if runs is not None:
        spec = spec.with_runs(runs)
    return _run(spec, out=Path(out), workers=workers, scheduler=scheduler, security=security, resume=resume,
                progress=progress)
