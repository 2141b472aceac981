"""``ringsim sweep``: run every point of a sweep file, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._common import add_json


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def register(sub):
    p = sub.add_parser(
        "sweep", help="run a sweep file (a scenario over axes), resumable, local or on Dask",
        description="Expand SWEEP.toml (a base scenario and axes over scenario keys) and "
                    "simulate every point, on a local process pool (default, every core), "
                    "in-process (--workers 1) or on a Dask cluster; write the metrics table "
                    "to HDF5 and print a per-formation summary.  A killed sweep continues "
                    "with --resume.")
    p.add_argument("sweep", metavar="SWEEP.toml", help="sweep file")
    p.add_argument("-o", "--output", default=None,
                   help="sweep file to write (default: SWEEP.h5 in the current folder)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="local worker processes (default: every core; 1 runs in-process); "
                        "with --dask-local the LocalCluster size")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                       help="send the runs to this Dask scheduler (needs the dask extra)")
    where.add_argument("--dask-local", action="store_true",
                       help="start a Dask LocalCluster (processes) and run on it")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true",
                       help="continue an interrupted sweep (only missing runs); on a "
                            "finished file, check it and report it complete")
    again.add_argument("--force", action="store_true",
                       help="overwrite a finished sweep file / discard an interrupted one")
    p.add_argument("--save-trajectories", action="store_true",
                   help="store position and velocity of every run under runs/<run_id>/")
    p.add_argument("--plot", action="store_true",
                   help="also draw the figures (comparison against the swept axis, "
                        "trajectories of one run per formation) next to the sweep file; "
                        "without -o everything goes into the folder SWEEP/")
    add_json(p)
    p.set_defaults(func=run)


def run(args):
    from ..sweep import load_sweep
    from ..sweeprun import format_summary, run_sweep

    sweep = load_sweep(args.sweep)
    stem = Path(args.sweep).stem
    output = args.output or (Path(stem) / f"{stem}.h5" if args.plot else f"{stem}.h5")
    if args.plot:  # refuse existing figures now, not after the sweep
        from .._h5util import check_writable
        from ..plot import sweep_figure_paths

        for path in sweep_figure_paths(sweep, Path(output).parent):
            check_writable(path, args.force)
    try:
        r = run_sweep(sweep, output, workers=args.workers, scheduler=args.scheduler,
                      dask_local=args.dask_local, resume=args.resume, force=args.force,
                      save_trajectories=args.save_trajectories)
    except KeyboardInterrupt:
        if Path(f"{output}.work").is_dir():
            print(f"ringsim sweep: the finished runs are kept in {output}.work/; continue "
                  f"with --resume", file=sys.stderr)
        raise
    status = ("already complete (nothing to run)" if r.already_complete
              else f"complete: {r.ran} simulated now, {r.reused} from the interrupted sweep")
    out = {"sweep": str(args.sweep), "output": str(r.path), "status": status,
           "runs": r.n_runs, "ran": r.ran, "reused": r.reused, "failed": r.failed,
           "collided": r.collided, "designs": r.designs, "executor": r.executor,
           "wall_time": r.wall_time,
           "runs_per_s": r.ran / r.wall_time if r.ran and r.wall_time > 0 else None,
           "summary": r.summary}
    if args.plot:
        from ..plot import sweep_figures

        figures = sweep_figures(sweep, r.path, Path(r.path).parent, force=args.force)
        out["figures"] = [str(p) for p, _ in figures]
    if not args.json:
        out["summary"] = "\n" + format_summary(r.summary)
    return out
