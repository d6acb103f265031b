"""`motion-cockpit analyze LOG.csv`: timing, latency, jitter at rest and safety events of a
session log, as text or JSON, optionally with a PNG report.

Exit code 0 when something was analysed (bad lines are warnings on stderr), 1 when nothing could
be read (missing file, no header) or the report could not be written. Headless: Qt is imported
only for --report, and then offscreen when there is no display.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from app.commands._arguments import fraction, seconds
from app.core.logs.analysis import (
    DEFAULT_REST_BAND,
    DEFAULT_REST_MIN_S,
    LogReadError,
    analyze_file,
    format_text,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "analyze",
        help="summarise a CSV session log (latency, jitter, e-stops); optional PNG report",
        description=(
            "Read a session log written by `bridge --log DIR` or the GUI and print its duration, "
            "frame and send rates, event→datagram latency percentiles, per-control jitter while "
            "the stick was held still (raw counts, normalised and final values, so a filter's "
            "effect is visible), and e-stops / failsafes. Malformed rows are reported by line "
            "and skipped."
        ),
    )
    p.add_argument(
        "log",
        metavar="LOG.csv",
        help="session log (session-*.csv, a regular file of at most 4 GiB)",
    )
    p.add_argument(
        "--report",
        type=Path,
        metavar="FILE.png",
        help="also draw a PNG report (a new or regular file; a FIFO or device is refused)",
    )
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument(
        "--rest-band",
        type=fraction,
        default=DEFAULT_REST_BAND,
        metavar="X",
        help=f"'at rest' = normalised value stays within ±X (default {DEFAULT_REST_BAND})",
    )
    p.add_argument(
        "--rest-min",
        type=seconds,
        default=DEFAULT_REST_MIN_S,
        metavar="S",
        help=f"... for at least S seconds (default {DEFAULT_REST_MIN_S})",
    )
    p.set_defaults(func=run_analyze)


def run_analyze(args: argparse.Namespace) -> int:
    from app.core import untrusted

    if not args.log.strip():
        print(
            "analyze: the log file name is empty; give the path of a session-*.csv", file=sys.stderr
        )
        return 1
    if args.report is not None:
        try:  # before the analysis: a FIFO named as the report must not wait for a reader
            untrusted.check_output_file(args.report)
        except untrusted.UntrustedInputError as exc:
            shown = untrusted.short_path(args.report)
            print(f"analyze: report not written: {shown}: {exc.message}", file=sys.stderr)
            return 1
    args.log = Path(args.log)
    try:
        data, result = analyze_file(args.log, rest_band=args.rest_band, rest_min_s=args.rest_min)
    except LogReadError as exc:
        print(f"analyze: {exc}", file=sys.stderr)
        return 1
    for warning in result.warnings:
        print(f"analyze: warning: {warning}", file=sys.stderr)
    if result.frames == 0:
        print(f"analyze: {args.log}: no readable frame rows", file=sys.stderr)
    report_path: Path | None = None
    if args.report is not None:
        if not (
            os.environ.get("QT_QPA_PLATFORM")
            or os.environ.get("DISPLAY")
            or os.environ.get("WAYLAND_DISPLAY")
        ):
            os.environ["QT_QPA_PLATFORM"] = "offscreen"
        from app.report import ReportError, render_report

        try:
            report_path = render_report(data, result, args.report)
        except ReportError as exc:
            print(f"analyze: report not written: {exc}", file=sys.stderr)
            return 1
    if args.json:
        payload = result.to_dict()
        payload["report"] = str(report_path) if report_path else None
        print(json.dumps(payload, indent=2, allow_nan=False, default=_json_number))
    else:
        print(format_text(result))
        if report_path is not None:
            print(f"  report        {report_path}")
    return 0 if result.frames > 0 or result.events else 1


def _json_number(value: object) -> object:
    # numpy scalars that slip into the result become plain numbers
    if hasattr(value, "item"):
        return value.item()  # type: ignore[no-any-return, attr-defined]
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")
