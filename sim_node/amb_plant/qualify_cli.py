"""amb-qualify: qualify a controller in-process (embedded placement): ISO 14839-3 sensitivity per
axis, ISO 14839-2 orbit, lift-off and restore, with a Markdown report and figures.

    amb-qualify                                      # the paper's PID, all four axes
    amb-qualify --controller my_law.yaml --report out/q --json out/q.json
    amb-qualify --controller my_law.yaml --compare pid --report out/cmp
    amb-qualify --set controller.Kd_s=0.5e-3 --channels x1,y1

Exit codes: 0 done (whatever the zones), 2 a bad parameter, controller file or excitation request
(one line naming it). JSON: ``sensitivity`` {axis: {peak, peak_db, peak_hz, zone, stable, ...}},
``zone`` (the worst), ``orbit``, ``liftoff``/``restore`` {linear, nonlinear}, ``response``.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import yaml
from tqdm import tqdm

from amb_control.lti import ControllerFileError, load_controller_file
from amb_params import ParameterError, cli_types, load_parameters
from amb_params.paths import unwritable

from .cli import _progress_bar
from .excitation import AXES, ExcitationError
from .qualify import QualifyOptions, qualify, total_samples


def _parse_set(items):
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep:
            raise ParameterError(f"--set {item!r} is not accepted: expected KEY=VALUE, e.g. controller.Kd_s=1e-3")
        out[key.strip()] = yaml.safe_load(value)
    return out


def _design(path, params):
    if path is None or path == "pid":
        return None
    return load_controller_file(path, 1.0 / params.controller.sample_rate)


def writable(option: str, path: str, is_dir: bool) -> None:
    """Refuse (ParameterError, one line) an output path that cannot be written, before any work and
    without creating anything (:func:`amb_params.paths.unwritable`: a ``--json`` that is a directory,
    a ``--report`` under a file, a read-only place)."""
    why = unwritable(path, kind="dir" if is_dir else "file")
    if why:
        raise ParameterError(f"option {option} = {path!r} is not accepted: cannot write: {why}")


def build_parser() -> argparse.ArgumentParser:
    ap = cli_types.ArgumentParser(prog="amb-qualify", description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", help="physics parameters YAML (default: amb_params/paper.yaml)")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="paper.yaml override, e.g. controller.Kp=3")
    ap.add_argument("--controller", metavar="FILE", help="controller file (transfer_function / state_space); "
                    "default: the paper's PID")
    ap.add_argument("--compare", metavar="FILE|pid", help="a second controller, qualified alike, side by side")
    ap.add_argument("--channels", default=",".join(AXES), help="axes to measure, e.g. x1,y1 (default all four)")
    ap.add_argument("--json", metavar="PATH", help="write the JSON summary here")
    ap.add_argument("--report", metavar="DIR", help="write qualification.md, figures and JSON here")
    ap.add_argument("--cb", choices=("ddcb", "sdcb"), default="ddcb")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--amplitude", type=float, metavar="V", help="excitation peak (V); default: the amplitude "
                    "rule's largest (orbit within 0.3 x clearance)")
    ap.add_argument("--f-min-hz", type=float, default=10.0)
    ap.add_argument("--f-max-hz", type=float, default=5100.0)
    ap.add_argument("--resolution-hz", type=float, default=10.0, help="line spacing (rounded to divide the speed)")
    ap.add_argument("--periods", type=int, default=2, help="measured multisine periods")
    ap.add_argument("--settle-periods", type=int, default=1)
    ap.add_argument("--no-liftoff", action="store_true")
    ap.add_argument("--no-restore", action="store_true")
    ap.add_argument("--no-nonlinear", action="store_true", help="lift-off/restore with the linear magnet only")
    ap.add_argument("--quiet", action="store_true", help="no progress bar and no per-step lines")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        params = load_parameters(args.params, _parse_set(args.set))
        channels = tuple(c.strip() for c in args.channels.split(",") if c.strip())
        options = QualifyOptions(channels=channels, f_min_hz=args.f_min_hz, f_max_hz=args.f_max_hz,
                                 resolution_hz=args.resolution_hz, amplitude_V=args.amplitude,
                                 settle_periods=args.settle_periods, periods=args.periods, catcher=args.cb,
                                 seed=args.seed, liftoff=not args.no_liftoff, restore=not args.no_restore,
                                 compare_magnet=not args.no_nonlinear)
        options.validated(1.0 / params.controller.sample_rate)
        if args.json:
            writable("--json", args.json, False)
        if args.report:
            writable("--report", args.report, True)
        designs = [(_design(args.controller, params), Path(args.controller).stem if args.controller else "PID")]
        if args.compare:
            designs.append((_design(args.compare, params),
                            "PID" if args.compare == "pid" else Path(args.compare).stem))
    except (ParameterError, ControllerFileError, ExcitationError) as exc:
        print(f"amb-qualify: {exc}", file=sys.stderr)
        return 2
    if len(designs) == 2 and designs[0][1] == designs[1][1]:
        designs[1] = (designs[1][0], designs[1][1] + " (compare)")
    # tqdm.write: the lines go above the progress bar instead of into it
    log = (lambda text: None) if args.quiet else (lambda text: tqdm.write(f"amb-qualify: {text}", file=sys.stderr))
    results = []
    for design, label in designs:
        n = total_samples(options, 1.0 / params.controller.sample_rate)
        bar = _progress_bar(n, f"qualify {label}", not args.quiet)
        try:
            r = qualify(params, design, options, progress=bar, log=log)
        except ExcitationError as exc:
            bar(0, done=True)
            print(f"amb-qualify: {exc}", file=sys.stderr)
            return 2
        bar(0, done=True)
        results.append(r)
        print(f"{label}: zone {r.zone} (" + ", ".join(
            f"{a} {c.summary}" for a, c in r.sensitivity.items())
            + f"); orbit zone {r.orbit.get('zone')}; {r.samples} samples in {r.wall_s:.1f} s")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        data = results[0].as_json()
        if len(results) > 1:
            data["compare"] = {"label": designs[1][1], **results[1].as_json()}
        Path(args.json).write_text(json.dumps(data, indent=1))
    if args.report:
        from .qualify_report import write_report    # matplotlib only when a report is asked for
        md = write_report(results, [label for _, label in designs], args.report)
        print(f"report: {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
