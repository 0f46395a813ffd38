"""amb-campaign: drop campaigns on Dask (parameter studies, ensembles, coast-downs).

    amb-campaign run study.yaml --out runs/study               # LocalCluster, one worker per core
    amb-campaign run study.yaml --out runs/study --workers 2
    amb-campaign run study.yaml --out runs/study --scheduler tcp://head-node:8786
    amb-campaign status runs/study
    amb-campaign report runs/study                              # runs/study/report/REPORT.md + figures

A run skips the drops already in DIR (content-hash keys) and writes each finished drop at once,
so Ctrl-C, a crash or a killed worker loses only drops that were still running; the same command
goes on from there; a DIR holding results that are not drops of the spec (another spec's, or
this one's with other code) is refused. Exit codes: 0 done, 1 some drops failed (DIR/failed/),
2 bad spec or arguments or a refused DIR, 3 engine unreachable, 130 interrupted.
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from tqdm import tqdm

from amb_params import cli_types
from amb_params.cli_types import integer, real
from amb_params.paths import unwritable

from .engine import Engine, EngineError, TaskFailure, scheduler_address_error
from .spec import SpecError, load_spec
from .store import ResultStore, StoreBusy
from .task import code_version, source_hash

PROG = "amb-campaign"


def _say(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def build_parser() -> argparse.ArgumentParser:
    ap = cli_types.ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run (or go on with) the drops of a spec")
    run.add_argument("spec", type=Path, help="study spec (YAML)")
    run.add_argument("--out", type=Path, required=True, metavar="DIR", help="results directory")
    where = run.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer(1), default=None, metavar="N",
                       help="LocalCluster of N single-threaded worker processes (default: one per core)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="use the running dask scheduler at ADDRESS (tcp://host:port) and its workers")
    run.add_argument("--connect-timeout", type=real(0.0, unit="seconds"), default=10.0, metavar="S",
                     help="give up on an unreachable scheduler after S seconds (default 10)")
    run.add_argument("--save-histories", action="store_true",
                     help="also write DIR/histories/<key>.npz per drop (decimated in coast-downs)")
    run.add_argument("--quiet", action="store_true", help="no progress bar")
    st = sub.add_parser("status", help="done / running / failed drops of DIR")
    st.add_argument("dir", type=Path)
    rep = sub.add_parser("report", help="Markdown report with figures from DIR/results.parquet")
    rep.add_argument("dir", type=Path)
    rep.add_argument("--out", type=Path, default=None, metavar="PATH",
                     help="report directory (default DIR/report)")
    rep.add_argument("--whirl-keys", nargs=2, default=None, metavar=("X", "Y"),
                     help="the two grid keys of the whirl map (default: the first two)")
    rep.add_argument("--bootstrap", type=integer(1), default=2000, metavar="N",
                     help="bootstrap resamples for the confidence intervals (default 2000)")
    return ap


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _todo(store, unique, save_histories):
    """The drops of the spec still to run (read only: nothing in DIR is written)."""
    done = store.finished_keys()
    return [t for t in unique if t.key not in done or (save_histories and not store.has_history(t.key))]


def cmd_run(args) -> int:
    try:
        campaign = load_spec(args.spec)
        tasks = campaign.tasks(save_history=args.save_histories)
    except SpecError as exc:
        _say(f"{args.spec}: {exc}")
        return 2
    why = unwritable(args.out, kind="dir")
    if why:
        _say(f"--out {str(args.out)!r}: the results cannot be written: {why}")
        return 2
    why = args.scheduler is not None and scheduler_address_error(args.scheduler)
    if why:
        _say(why)
        return 3                       # the documented code of an engine that cannot be reached
    unique = list({t.key: t for t in tasks}.values())
    store = ResultStore(args.out)
    # Ctrl-C and SIGTERM alike: KeyboardInterrupt -> exit 130 with everything finished saved. SIGINT
    # explicitly too: a process whose parent ignores SIGINT (started in the background by a script,
    # nohup, some CI runners) inherits the ignore and would never see Python's default handler
    signal.signal(signal.SIGTERM, _interrupt)
    signal.signal(signal.SIGINT, _interrupt)
    engine = None
    try:
        # another spec's results (or this spec's run by other code) are refused before any work
        foreign = (store.finished_keys() | set(store.failed_keys())) - {t.key for t in unique}
        if foreign:
            _say(f"--out {args.out} is refused: it holds {len(foreign)} results that are not drops of {args.spec} "
                 f"(another spec's, or this spec's run by other code than src:{source_hash()}); give a new "
                 f"--out directory")
            return 2
        # the engine first: a scheduler that cannot be reached leaves DIR as it was (nothing created)
        if _todo(store, unique, args.save_histories):
            engine = Engine(workers=args.workers, scheduler=args.scheduler,
                            connect_timeout=args.connect_timeout).__enter__()
        try:
            store.lock()
        except (StoreBusy, OSError) as exc:
            _say(str(exc))
            return 2
        try:
            store.compact()
            todo = _todo(store, unique, args.save_histories)
            store.write_json(store.campaign, {
                "spec_file": str(args.spec.resolve()), "spec": args.spec.read_text(), "code_version": code_version(),
                "coordinates": list(campaign.coordinates), "keys": [t.key for t in unique], "written": time.time()})
            n_done = len(unique) - len(todo)
            _say(f"{len(unique)} drops ({len(campaign.points)} points x {len(campaign.catchers)} catchers x "
                 f"{len(campaign.seeds)} seeds): {n_done} done, {len(todo)} to run")
            code = 0
            if todo:
                if engine is None:     # another driver removed results meanwhile
                    engine = Engine(workers=args.workers, scheduler=args.scheduler,
                                    connect_timeout=args.connect_timeout).__enter__()
                code = _run_todo(args, store, engine, todo, len(unique), n_done)
            rows = store.compact()
            _say(f"{rows} rows in {store.results}")
            return code
        finally:
            store.unlock()
    except EngineError as exc:
        _say(str(exc))
        return 3
    except KeyboardInterrupt:
        _say("interrupted before any drop ran; what DIR held is as it was")
        return 130
    finally:
        if engine is not None:
            engine.close()


def _run_todo(args, store, engine, todo, total, n_done) -> int:
    started = time.time()
    failed = 0
    finished = 0
    mine = code_version()
    warned = set()
    progress = {"pid": os.getpid(), "host": socket.gethostname(), "started": started, "total": total,
                "done_before": n_done, "to_run": len(todo)}
    counts = {"finished": 0, "failed": 0}
    lock = threading.Lock()

    def publish(engine, **extra):
        with lock:
            store.write_json(store.progress, {**progress, **counts, "in_flight": engine.processing(),
                                              "updated": time.time(), **extra})
    try:
        progress.update(scheduler=engine.address, dashboard=engine.dashboard_link)
        _say(f"dask scheduler {engine.address}, {engine.n_workers()} workers; "
             f"dashboard {engine.dashboard_link or '(none)'}")
        bar = tqdm(total=len(todo), desc="drops", unit="drop", file=sys.stderr, disable=args.quiet)
        stop = threading.Event()
        refresher = threading.Thread(target=_refresh, args=(stop, publish, engine), daemon=True)
        refresher.start()
        try:
            for task, outcome in engine.run(todo):
                if isinstance(outcome, TaskFailure):
                    failed += 1
                    store.write_failure(task.key, outcome.text, {"point": dict(task.point),
                                                                 "catcher": task.catcher, "seed": task.seed})
                    bar.write(f"{PROG}: drop {task.key} ({task.catcher}, seed {task.seed}, "
                              f"{dict(task.point)}) failed: {outcome}")
                else:
                    row = outcome["row"]
                    if outcome["history"] is not None:
                        store.write_history(task.key, outcome["history"])
                    store.write_row(row)
                    if row["code_version"] != mine and row["worker"] not in warned:
                        warned.add(row["worker"])
                        bar.write(f"{PROG}: worker {row['worker']} runs other code ({row['code_version']}; "
                                  f"this driver: {mine})")
                finished += 1
                counts.update(finished=finished, failed=failed)
                bar.update(1)
                bar.set_postfix(failed=failed)
                publish(engine)
        finally:
            stop.set()
            refresher.join()
        bar.close()
        engine.close()
    except KeyboardInterrupt:
        _say(f"interrupted: {finished - failed} drops finished in this run are saved; "
             f"{len(todo) - finished} not run. Run the same command again to go on.")
        store.write_json(store.progress, {**progress, "finished": finished, "failed": failed, "in_flight": [],
                                          "ended": time.time(), "interrupted": True})
        store.compact()
        return 130
    store.write_json(store.progress, {**progress, "finished": finished, "failed": failed, "in_flight": [],
                                      "ended": time.time()})
    wall = time.time() - started
    _say(f"{finished - failed} drops in {wall:.1f} s ({3600 * (finished - failed) / max(wall, 1e-9):.0f} "
         f"drops/hour){f'; {failed} failed, see {store.failed}' if failed else ''}")
    return 1 if failed else 0


def _refresh(stop, publish, engine, period=2.0):
    """Keep progress.json's keys in flight current for `amb-campaign status` between results."""
    while not stop.wait(period):
        try:
            publish(engine)
        except Exception:        # the engine is closing; the driver writes the final state
            return


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def cmd_status(args) -> int:
    store = ResultStore(args.dir)
    if not store.dir.is_dir():
        _say(f"{args.dir} is not a campaign directory")
        return 2
    info = json.loads(store.campaign.read_text()) if store.campaign.exists() else {}
    keys = info.get("keys", [])
    finished = store.finished_keys()
    failed = {k: v for k, v in store.failed_keys().items() if k not in finished}
    in_spec = set(keys)
    done = len(finished & in_spec) if keys else len(finished)
    prog = json.loads(store.progress.read_text()) if store.progress.exists() else {}
    running = (bool(prog) and "ended" not in prog and prog.get("host") == socket.gethostname()
               and _alive(int(prog.get("pid", -1))))
    in_flight = [k for k in prog.get("in_flight", []) if k not in finished] if running else []
    print(f"campaign {store.dir}" + (f" (spec {info['spec_file']})" if info.get("spec_file") else ""))
    if keys:
        print(f"  drops in the spec: {len(keys)}")
    print(f"  done:    {done}" + (f"   (+{len(finished - in_spec)} rows of other specs)" if keys and
                                   finished - in_spec else ""))
    print(f"  running: {len(in_flight)}" + (f"   (driver pid {prog['pid']}, dashboard {prog.get('dashboard')})"
                                            if running else "   (no driver running)"))
    print(f"  failed:  {len(failed)}" + (f"   (see {store.failed})" if failed else ""))
    if keys:
        print(f"  pending: {len(keys) - done - len(in_flight) - len(set(failed) & in_spec)}")
    for key, err in list(failed.items())[:5]:
        last = [line for line in err.strip().splitlines() if line.strip()][-1:] or [""]
        print(f"    {key}: {last[0]}")
    return 0


def cmd_report(args) -> int:
    # Loaded here only: the plotting stack (matplotlib, scipy.stats) costs 2-4 s of start-up,
    # which `run`, `status` and every refused spec would otherwise pay.
    from .report import write_campaign_report
    store = ResultStore(args.dir)
    if store.read_table() is None:
        _say(f"{args.dir} holds no results")
        return 2
    out = args.out or store.dir / "report"
    why = unwritable(out, kind="dir")
    if why:
        _say(f"--out {str(out)!r}: the report cannot be written: {why}")
        return 2
    try:
        path = write_campaign_report(store, out, whirl_keys=args.whirl_keys,
                                     n_boot=args.bootstrap)
    except ValueError as exc:
        _say(str(exc))
        return 2
    print(f"{PROG}: report written to {path}")
    return 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return {"run": cmd_run, "status": cmd_status, "report": cmd_report}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
