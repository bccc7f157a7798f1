"""``odin-cosim campaign FILE [--workers N | --scheduler ADDRESS] [--runs N] [--out DIR] [--db FILE] [--resume]``.

Validates the campaign file and the options (exit 2 with one message,
nothing written), runs it (:func:`odin_cosim.verify.campaign.runner.run_campaign`,
rows committed to DIR/campaign.db as they arrive), then writes
``campaign.json``, ``campaign.html`` and each failing run's scenario file into
DIR (and with ``--junit FILE`` the verdicts as JUnit XML).  Exit code 0 when accepted, or when no ``[acceptance]`` gate is set and no
run failed (it then says "no acceptance gate set", never "accepted"), 1 when an
``[acceptance]`` bound is exceeded or runs failed (or are missing), 2 on bad input.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from odin_cosim.cli.common import check_output_dir, check_output_file, show_progress, write_json_file, write_junit
from odin_cosim.files import atomic_write_text

__all__ = ["add_campaign_parser", "campaign_command", "run_and_write_campaign", "write_campaign", "junit_failing", "fmt_rate"]


def add_campaign_parser(sub) -> None:
    """The ``campaign`` subcommand's arguments."""
    camp = sub.add_parser("campaign", help="run many scenarios x controller configurations on Dask; verdicts")
    camp.add_argument("file", type=Path, help="the campaign .toml file")
    where = camp.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, default=None, help="local process workers (default one per core; 1: serial)")
    where.add_argument("--scheduler", default=None,
                       help="a running Dask scheduler, e.g. tls://10.0.0.5:8786 (or tcp:// on a trusted network)")
    camp.add_argument("--tls-ca-file", type=Path, default=None, help="with a tls:// scheduler: the CA that signed its certificates")
    camp.add_argument("--tls-cert", type=Path, default=None, help="with a tls:// scheduler: this client's certificate (PEM)")
    camp.add_argument("--tls-key", type=Path, default=None, help="with a tls:// scheduler: the private key of --tls-cert (PEM)")
    camp.add_argument("--runs", type=int, default=None, help="scenarios per configuration (overrides the file)")
    camp.add_argument("--out", type=Path, default=None, help="output folder (default reports/NAME)")
    camp.add_argument("--db", type=Path, default=None, help="the SQLite file (default DIR/campaign.db)")
    camp.add_argument("--resume", action="store_true", help="continue the campaign stored in the database")
    camp.add_argument("--no-progress", action="store_true", help="do not show a progress bar")
    camp.add_argument("--junit", type=Path, default=None, metavar="FILE",
                      help="also write the verdicts as JUnit XML (a test case per gate, run set and STL formula) for CI")


def write_campaign(result) -> dict[str, Path]:
    """Write a CampaignResult's failing scenario files, ``campaign.json`` and ``campaign.html`` into its folder.

    The failing runs are read from the store a batch at a time as their files are written.
    """
    from odin_cosim.report.campaign_report import render_campaign_report
    from odin_cosim.verify.campaign.columns import columns_from_rows

    out = result.out
    out.mkdir(parents=True, exist_ok=True)
    name = result.doc["name"]
    folders: set[str] = set()
    for r in result.failing:
        path = r["file"]  # a str: no Path per file (a million-field campaign writes hundreds of thousands)
        folder = os.path.dirname(path)
        if folder not in folders:
            Path(folder).mkdir(exist_ok=True)
            folders.add(folder)
        why = ", ".join(r["why"]) + (f" ({r['error']})" if r.get("error") else "")
        header = f"# Failing run of campaign {name!r}: {why}\n# Replay: odin-cosim run {path}\n"
        atomic_write_text(path, header + r["scenario_toml"])
    files = {"json": write_json_file(out / "campaign.json", result.json_document(), make_parent=False)}
    runs = result.columns if result.columns is not None else columns_from_rows(result.rows, list(result.doc["configs"]))
    files["html"] = atomic_write_text(out / "campaign.html", render_campaign_report(result.doc, runs, result.failing))
    return files


def junit_failing(result) -> list[dict]:
    """The failing runs a campaign's JUnit XML names (the first of each kind per configuration, and each
    formula's least robust run), not every failing run."""
    failing = result.failing
    if not hasattr(failing, "representatives"):
        return list(failing)
    worst = [(config, s["worst_idx"]) for config, v in result.doc["configs"].items()
             for s in (v.get("stl") or {}).values() if s.get("worst_idx") is not None]
    return failing.representatives(worst)


def run_and_write_campaign(spec, *, out: Path, junit: Path | None = None, **options) -> dict:
    """Run a campaign (:func:`~odin_cosim.verify.campaign.runner.run_campaign`, same options) and write its files.

    ``junit`` (``--junit FILE``): also write the verdicts there as JUnit XML
    (:func:`odin_cosim.report.junit.campaign_junit`).

    Returns
    -------
    dict
        The ``campaign.json`` document (non-finite numbers as they are).
    """
    from odin_cosim.verify.campaign.runner import run_campaign

    result = run_campaign(spec, out=out, **options)
    write_campaign(result)
    if junit is not None:
        from odin_cosim.report.junit import campaign_junit

        write_junit(junit, campaign_junit(result.json_document(), junit_failing(result)))
    return result.doc


def fmt_rate(rate, ci) -> str:
    """``0.012 [0.004, 0.031]`` (or ``-``)."""
    if rate is None or ci is None:
        return "-"
    return f"{_g(rate)} [{_g(ci[0])}, {_g(ci[1])}]"


def _g(x: float) -> str:
    if x == 0:
        return "0"
    return f"{x:.3g}" if abs(x) >= 1e-3 else f"{x:.2e}"


def _summary_lines(doc: dict) -> list[str]:
    lines = [f"{'config':<12} {'done':>6} {'failed':>6}  {'collision rate [95% CI]':<28} {'violation rate [95% CI]':<28} {'goal missed [95% CI]':<28} {'min clear':>9}"]
    for name, v in doc["configs"].items():
        mc = "-" if v["min_clearance_m"] is None else f"{v['min_clearance_m']:.3f}"
        lines.append(
            f"{name:<12} {v['completed']:>6} {v['failed']:>6}  {fmt_rate(v['collision_rate'], v['collision_rate_ci']):<28} "
            f"{fmt_rate(v['violation_rate'], v['violation_rate_ci']):<28} {fmt_rate(v['goal_missed_rate'], v['goal_missed_ci']):<28} {mc:>9}"
        )
    return lines


def _stl_lines(doc: dict) -> list[str]:
    """One line per configuration and STL formula: runs violating it, the rate's exact interval, the worst robustness."""
    lines = []
    for name, v in doc["configs"].items():
        for formula, s in (v.get("stl") or {}).items():
            worst = "-" if s["min_robustness"] is None else f"{s['min_robustness']:.4g} (run {s['worst_idx']})"
            lines.append(f"stl.{formula} on {name}: {s['violations']} of {s['evaluated']} runs violate it, rate "
                         f"{fmt_rate(s['violation_rate'], s['violation_rate_ci'])}, least robustness {worst}")
    return lines


def _security(args: argparse.Namespace):
    """The TLS security of ``--scheduler`` (checked before any work), or None; warns of plain remote TCP."""
    from odin_cosim.errors import InputError
    from odin_cosim.verify.campaign.cluster import cluster_security, is_plain_remote

    files = {"ca_file": args.tls_ca_file, "cert": args.tls_cert, "key": args.tls_key}
    if args.scheduler is None:
        if any(v is not None for v in files.values()):
            raise InputError("--tls-ca-file, --tls-cert and --tls-key go with --scheduler tls://HOST:PORT")
        return None
    security = cluster_security(args.scheduler, **files)
    if security is None and is_plain_remote(args.scheduler):
        print(f"odin-cosim: warning: --scheduler {args.scheduler} is plain TCP: whoever reaches that port can run "
              "code on the workers and read the results; use tls:// with certificates (see the README)", file=sys.stderr)
    elif security is not None:
        print(f"campaign: TLS to {args.scheduler} (CA {security.tls_ca_file}, client certificate {security.tls_client_cert})")
    return security


def campaign_command(args: argparse.Namespace) -> int:
    """The ``odin-cosim campaign`` subcommand; returns the exit code."""
    from odin_cosim.verify.campaign.spec import load_campaign

    spec = load_campaign(args.file)
    if args.runs is not None:
        spec = spec.with_runs(args.runs)
    out = args.out if args.out is not None else Path("reports") / spec.name
    check_output_dir(out)
    if args.db is not None:
        check_output_file(args.db, "--db")
    junit = getattr(args, "junit", None)
    if junit is not None:
        check_output_file(junit, "--junit")
    security = _security(args)
    doc = run_and_write_campaign(
        spec, out=out, db=args.db, workers=args.workers, scheduler=args.scheduler, security=security,
        resume=args.resume, progress=show_progress(args), junit=junit,
    )
    print(f"campaign {spec.name}: {spec.runs} scenarios x {len(spec.configs)} configurations, "
          f"{doc['executed_runs']} run now ({doc['resumed_runs']} resumed), {doc['wall_s']:.1f} s"
          + (f", {doc['runs_per_min']:.1f} runs/min" if doc["runs_per_min"] else "")
          + (f", median {doc['overhead_ms_median']:.0f} ms per run outside the closed loop" if doc["overhead_ms_median"] is not None else ""))
    print("\n".join(_summary_lines(doc) + _stl_lines(doc)))
    for p in doc["paired"]:
        o = p["outcomes"]
        print(f"paired {p['a']} vs {p['b']} on {p['fields']} fields: collision only {p['a']} {o['collision']['only_a']}, "
              f"only {p['b']} {o['collision']['only_b']}; violation only {p['a']} {o['violation']['only_a']}, "
              f"only {p['b']} {o['violation']['only_b']}")
    print(f"wrote {out / 'campaign.json'}, {out / 'campaign.html'}, {doc['db']}" + (f", {junit}" if junit is not None else ""))
    if doc["accepted"] is None and not doc["reasons"]:
        print("no acceptance gate set: add an [acceptance] table (e.g. max_collision_rate = 1e-3) for a verdict")
        return 0
    if doc["accepted"]:
        print("accepted")
        return 0
    for reason in doc["reasons"]:
        print(f"not accepted: {reason}", file=sys.stderr)
    return 1
