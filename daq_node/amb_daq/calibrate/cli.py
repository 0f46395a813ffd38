"""amb-calibrate: fit paper.yaml parameters of the model to a recorded drop or to target figures.

    amb-calibrate bags/<run> --fit contact.mu_dynamic=0.05:0.19 --out runs/cal
    amb-calibrate targets.yaml --fit contact.mu_dynamic=0.05:0.19 --fit contact.damping_factor_s_per_m=0.05:0.5 \\
        --out runs/cal --catcher ddcb --seeds 4 --workers 2
    amb-calibrate targets.yaml --fit KEY=LO:HI --out runs/cal --scheduler tcp://head-node:8786

SOURCE is a bag directory recorded by daq_node (only its DAQ channels are read: stripe speeds,
IR temperatures, probe displacements, and the rig's power-cut / restore commands) or a YAML of
target figures with uncertainties (amb_daq.calibrate.targets). Writes DIR/calibration.json and
DIR/calibration.md with figures. Exit codes: 0 done, 1 a drop failed, 2 bad input (one line, before
any drop runs), 3 engine unreachable, 130 interrupted.
"""
from __future__ import annotations

import argparse
import itertools
import math
import signal
import sys
from pathlib import Path

# only light modules here: the input is checked with these, in well under a second, before the
# plant library (numba), dask, scipy and matplotlib are imported (in main, after the checks)
from amb_params import ParameterError, cli_types, load_parameters
from amb_params.cli_types import integer, real

from .spec import FitKey
from .targets import CATCHERS, MAX_AFTER_DROP_S, MIN_AFTER_DROP_S, TargetsError, load_source

PROG = "amb-calibrate"
DEFAULT_AFTER_DROP_S = 0.3


class InputError(ValueError):
    """Bad input: one line, exit 2."""


def _say(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def parse_fit(text: str) -> FitKey:
    """``KEY=LO:HI`` -> FitKey (InputError naming the entry otherwise)."""
    key, eq, rng = text.partition("=")
    lo, colon, hi = rng.partition(":")
    if not eq or not colon or not key.strip():
        raise InputError(f"--fit {text!r}: accepted KEY=LO:HI (a paper.yaml key and its search range)")
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        raise InputError(f"--fit {text!r}: LO and HI must be numbers") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise InputError(f"--fit {text!r}: LO and HI must be finite")
    if not low < high:
        raise InputError(f"--fit {key} = {lo}:{hi}: LO must be below HI")
    return FitKey(key.strip(), low, high)


def _tree(params_file, overrides) -> dict:
    """The parameter tree as plain dicts (raises the loader's ParameterError for a bad override),
    as amb_plant.campaign.task.resolve_parameters gives it, without importing the plant library."""
    return load_parameters(params_file, overrides).raw_tree()


def check_keys(keys, params_file=None) -> None:
    """Every key a numeric paper.yaml key, every corner of the search box accepted by the loader."""
    seen = set()
    for k in keys:
        if k.key in seen:
            raise InputError(f"--fit {k.key} is given twice")
        seen.add(k.key)
    base = _tree(params_file, {})
    for k in keys:
        node = base
        for part in k.key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is None:
            try:
                _tree(params_file, {k.key: k.low})
            except ParameterError as exc:
                raise InputError(f"--fit {k.key}: {exc}") from None
            raise InputError(f"--fit {k.key} is not a paper.yaml key")
        if isinstance(node, (bool, str, dict, list)):
            raise InputError(f"--fit {k.key} = {node!r} in paper.yaml is not a number and cannot be fitted")
    for corner in itertools.product(*[(k.low, k.high) for k in keys]):
        over = {k.key: v for k, v in zip(keys, corner)}
        try:
            _tree(params_file, over)
        except ParameterError as exc:
            raise InputError(f"--fit: the search box corner {over} is refused: {exc}") from None


def build_parser() -> argparse.ArgumentParser:
    ap = cli_types.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("source", metavar="SOURCE", help="bag directory recorded by daq_node, or a targets YAML")
    ap.add_argument("--fit", action="append", required=True, metavar="KEY=LO:HI",
                    help="a paper.yaml key and its search range (file units); repeat for more keys")
    ap.add_argument("--out", type=Path, required=True, metavar="DIR", help="output directory")
    ap.add_argument("--catcher", choices=CATCHERS, default=None,
                    help="catcher of the model's drops (default: the bag's / the targets file's, else ddcb)")
    ap.add_argument("--seeds", type=integer(2), default=4, metavar="N",
                    help="seeds 1..N at every point (default 4)")
    where = ap.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer(1), default=None, metavar="N",
                       help="LocalCluster of N single-threaded workers (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDR", help="a running dask scheduler (tcp://host:port)")
    ap.add_argument("--connect-timeout", type=real(0.0, unit="seconds"), default=10.0, metavar="S",
                    help="give up on an unreachable scheduler after S seconds (default 10)")
    ap.add_argument("--points", type=integer(2), default=8, metavar="N",
                    help="Sobol design points per round (default 8)")
    ap.add_argument("--rounds", type=integer(1), default=2, metavar="N",
                    help="design rounds, each in the previous round's widened interval (default 2)")
    ap.add_argument("--bootstrap", type=integer(20), default=200, metavar="N",
                    help="bootstrap resamples for the intervals (default 200)")
    ap.add_argument("--after-drop", type=real(0.0, unit="seconds"), default=None, metavar="S",
                    help=f"model drop length after the cut (default: the recording's, else "
                         f"{DEFAULT_AFTER_DROP_S:g} s)")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        keys = [parse_fit(t) for t in args.fit]
        check_keys(keys)
        if args.out.exists() and not args.out.is_dir():
            raise InputError(f"--out {args.out} exists and is not a directory")
        targets = load_source(args.source)
        if args.catcher and targets.kind == "bag" and targets.catcher and args.catcher != targets.catcher:
            raise InputError(f"--catcher {args.catcher}: the bag {args.source} recorded a {targets.catcher} drop")
        catcher = args.catcher or targets.catcher or "ddcb"
        if catcher == "sdcb":
            shown = [n for n in targets.figures if n not in ("t_bo_s", "speed_ratio")]
            if not shown:
                raise InputError(f"catcher sdcb: an SDCB has no intermediate race; {args.source} gives only "
                                 "t_bo_s / speed_ratio")
        after = args.after_drop or targets.after_drop_s or DEFAULT_AFTER_DROP_S
        if not MIN_AFTER_DROP_S <= after <= MAX_AFTER_DROP_S:
            raise InputError(f"--after-drop {after:g} is out of range: accepted {MIN_AFTER_DROP_S:g}.."
                             f"{MAX_AFTER_DROP_S:g} s")
    except (InputError, TargetsError) as exc:
        _say(str(exc))
        return 2
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    try:
        # the work's modules, once the input is accepted (a second or more: numba's cache, dask)
        from amb_plant.campaign.engine import Engine, EngineError
        from . import report                                    # matplotlib: after the input checks
        from .run import CalibrationError, calibrate            # the plant library: after the input checks
    except KeyboardInterrupt:
        _say("interrupted: nothing written")
        return 130
    seeds = list(range(1, args.seeds + 1))
    _say(f"{len(targets.figures)} figures from {args.source} ({', '.join(targets.figures)}); fitting "
         f"{', '.join(k.key for k in keys)}; {(args.rounds * args.points + 1) * len(seeds)} drops of {after:g} s")
    try:
        with Engine(workers=args.workers, scheduler=args.scheduler, connect_timeout=args.connect_timeout) as engine:
            _say(f"dask scheduler {engine.address}, {engine.n_workers()} workers; "
                 f"dashboard {engine.dashboard_link or '(none)'}")
            result = calibrate(engine, targets, keys, catcher, seeds, after, args.points, args.rounds,
                               args.bootstrap, progress=not args.quiet)
    except EngineError as exc:
        _say(str(exc))
        return 3
    except CalibrationError as exc:
        _say(str(exc))
        return 1
    except KeyboardInterrupt:
        _say("interrupted: nothing written")
        return 130
    path = report.write(result, targets.recording, args.out)
    for key, f in result["fitted"].items():
        print(f"{key} = {f['value']:.6g}  (95 % interval {f['ci95'][0]:.6g} .. {f['ci95'][1]:.6g})")
    _say(f"{result['drops']} drops in {result['wall_s']:.0f} s; written {path} and {path.with_suffix('.md')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
