"""amb-drop: levitate at 200 Hz, cut the AMB power at the lowest orbit point, drop (in-process).

    amb-drop --cb ddcb --json out/ddcb.json --save out/ddcb.npz
    amb-drop --cb sdcb --ensemble 8            # median and range over 8 seeds, all cores
    amb-drop --report out/REPORT.md --ensemble 8 --sensitivity   # DDCB vs SDCB vs the paper

The controller is the same amb_control PID/relay the ROS controller_node runs (embedded
placement). JSON summary keys: see :data:`SUMMARY_KEYS` (SI; null where not applicable).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml
from tqdm import tqdm

from amb_params import ParameterError, cli_types, load_parameters
from amb_params.paths import unwritable

from .campaign.ensemble import ensemble_statistics, run_ensemble
from .integrate.tableaus import METHODS
from .report import write_report
from .scenario import run_drop
from .streamed_drop import EVENT_KINDS
from .summary import SUMMARY_KEYS, summarise
from .truth import TRUTH_COLUMNS

__all__ = ["SUMMARY_KEYS", "summarise", "run_one", "run_ensemble", "ensemble_statistics", "main"]


def run_one(params, catcher, seed, after_drop, rtol=None, method=None, progress=None):
    return run_drop(params, catcher, seed=seed, after_drop=after_drop, rtol=rtol, method=method,
                    progress=progress)


def history_arrays(result) -> dict:
    """The arrays of ``amb-drop --save``: plain dtypes only, so ``np.load`` reads them as is.

    ``t`` (s), ``t_cut`` (s), ``truth`` (rows x ``columns``); the events as the campaign's histories
    hold them: ``event_t`` (s), ``event_kind`` (index into ``event_kinds``), ``event_cb`` (0 left,
    1 right, -1 none), ``event_detail``.
    """
    kinds = list(EVENT_KINDS) + sorted({e.kind for e in result.events} - set(EVENT_KINDS))
    return {"t": result.t, "t_cut": result.t_cut, "truth": result.truth, "columns": np.array(TRUTH_COLUMNS),
            "event_t": np.array([e.t for e in result.events], dtype=float),
            "event_kind": np.array([kinds.index(e.kind) for e in result.events], dtype=np.int8),
            "event_cb": np.array([e.cb for e in result.events], dtype=np.int8),
            "event_detail": np.array([str(e.detail) for e in result.events], dtype=str),
            "event_kinds": np.array(kinds, dtype=str)}


def _progress_bar(total, text, enabled):
    """A progress display on stderr (tqdm)."""
    if not enabled:
        return lambda n, done=False: None
    bar = tqdm(total=total, desc=text, file=sys.stderr, leave=True)

    def update(n, done=False):
        if done:
            bar.close()
        else:
            bar.update(n)
    return update


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o))


def build_parser():
    ap = cli_types.ArgumentParser(prog="amb-drop", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cb", choices=("ddcb", "sdcb"), default="ddcb", help="catcher bearing type")
    ap.add_argument("--after-drop", type=float, default=0.5, metavar="SECONDS",
                    help="simulated time after the power cut (default 0.5 s)")
    ap.add_argument("--seed", type=int, default=0,
                    help="seeds what the paper leaves open: cage angles and the drop phase")
    ap.add_argument("--params", type=Path, default=None, help="parameter YAML (default: the paper's)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override one parameter, e.g. --set contact.mu_dynamic=0.05 (repeatable)")
    ap.add_argument("--rtol", type=float, default=None, help="integrator relative tolerance")
    ap.add_argument("--method", choices=tuple(METHODS), type=str.upper, default=None,
                    help="integration method (default: simulation.method of the parameter file)")
    ap.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the JSON summary")
    ap.add_argument("--save", type=Path, default=None, metavar="PATH", help="write time histories (npz)")
    ap.add_argument("--ensemble", type=int, default=None, metavar="N",
                    help="run seeds seed..seed+N-1 on a local dask cluster (amb-campaign's engine); "
                         "report median and range")
    ap.add_argument("--processes", type=int, default=None,
                    help="dask worker processes of --ensemble (default: one per core)")
    ap.add_argument("--report", type=Path, default=None, metavar="PATH",
                    help="with --ensemble: Markdown report, DDCB beside SDCB beside the paper")
    ap.add_argument("--sensitivity", action="store_true",
                    help="with --report: add ensembles over the named assumptions (docs/model.md §9)")
    ap.add_argument("--quiet", action="store_true", help="no progress display")
    return ap


def _parse_overrides(items):
    out = {}
    for item in items:
        if "=" not in item:
            raise ParameterError(f"--set {item!r}: expected KEY=VALUE")
        key, value = item.split("=", 1)
        out[key.strip()] = yaml.safe_load(value)
    return out


def _refusal(args) -> str | None:
    """The one line that refuses the command line (parameter, value, accepted range), or None."""
    if not (0.0 < args.after_drop <= 10.0):
        return f"--after-drop = {args.after_drop!r} is out of range: accepted (0, 10] s"
    if args.processes is not None and args.processes < 1:
        return f"--processes = {args.processes} is out of range: accepted >= 1"
    if args.seed < 0:
        return f"--seed = {args.seed} is out of range: accepted a whole number >= 0"
    if args.ensemble is not None and args.ensemble < 1:
        return f"--ensemble = {args.ensemble} is out of range: accepted a whole number >= 1 (drops)"
    if args.report is not None and args.ensemble is None:
        return "--report needs --ensemble N (the report compares ensembles of N seeds)"
    if args.sensitivity and args.report is None:
        return "--sensitivity needs --report PATH (the sensitivities are a section of the report)"
    if args.processes is not None and args.ensemble is None:
        return "--processes needs --ensemble N (a single drop runs in this process)"
    if args.save is not None and args.ensemble is not None:
        return "--save writes one drop's time histories: not with --ensemble"
    for name, path in (("--json", args.json), ("--save", args.save), ("--report", args.report)):
        why = unwritable(path) if path is not None else None
        if why:
            return f"{name} = {str(path)!r} cannot be written: {why}"
    return None


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    refusal = _refusal(args)
    if refusal:
        print(f"amb-drop: {refusal}", file=sys.stderr)
        return 2
    try:
        overrides = _parse_overrides(args.set)
        # --rtol is checked against the range of simulation.relative_tolerance (one source of truth)
        checked = overrides if args.rtol is None else {**overrides, "simulation.relative_tolerance": args.rtol}
        params = load_parameters(args.params, checked)
    except ParameterError as exc:
        print(f"amb-drop: {'--rtol: ' if args.rtol is not None and 'relative_tolerance' in str(exc) else ''}{exc}",
              file=sys.stderr)
        return 2
    if args.ensemble is not None:
        seeds = range(args.seed, args.seed + args.ensemble)
        if args.report:
            write_report(args.report, args.params, overrides, seeds, args.after_drop, args.rtol,
                         args.method, args.processes, sensitivity=args.sensitivity,
                         progress=not args.quiet)
            print(f"amb-drop: report written to {args.report}")
            return 0
        summaries = run_ensemble(args.params, overrides, args.cb, seeds, args.after_drop, args.rtol,
                                 args.method, args.processes, progress=not args.quiet)
        for s in summaries:
            s.pop("_max_temperature_rise_K", None)
        out = {"cb": args.cb, "seeds": list(seeds), "statistics": ensemble_statistics(summaries),
               "runs": summaries}
        text = json.dumps(out, indent=2, default=_json_default)
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(text)
        print(text)
        return 0

    bar = _progress_bar(100, f"{args.cb} drop", not args.quiet)
    last = [0]

    def progress(fraction, text):
        pct = int(fraction * 100)
        if pct > last[0]:
            bar(pct - last[0])
            last[0] = pct

    t0 = time.perf_counter()
    result = run_one(params, args.cb, args.seed, args.after_drop, args.rtol, args.method, progress)
    bar(0, done=True)
    summary = summarise(result)
    text = json.dumps(summary, indent=2, default=_json_default)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(text + "\n")
    if args.save:
        args.save.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.save, **history_arrays(result))
    print(text)
    print(f"amb-drop: {summary['simulated_s']:.3f} s simulated in {result.wall_s:.2f} s wall "
          f"({summary['simulated_s'] / max(result.wall_s, 1e-9):.2f} simulated s per wall s; "
          f"levitation {result.levitation_wall_s:.2f} s, total {time.perf_counter() - t0:.2f} s)",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
