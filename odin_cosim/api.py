"""The entry points of the Python API that stand for a whole command: verify and run a campaign.

``odin_cosim.verify(...)`` and ``odin_cosim.run_campaign(...)`` do what
``odin-cosim verify`` and ``odin-cosim campaign`` do and return the results
those commands write (``result.to_dict()`` is ``verification.json``,
``result.json_document()`` is ``campaign.json``); writing the HTML reports is
left to the caller (:mod:`odin_cosim.cli.verify`, :mod:`odin_cosim.cli.campaign`).
"""

from __future__ import annotations

from pathlib import Path

from odin_cosim.verify.verification import verify

__all__ = ["verify", "run_campaign"]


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
