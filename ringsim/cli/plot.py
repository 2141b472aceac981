"""``ringsim plot KIND FILE``: the paper figures from run, sweep, grid and size-study files."""

from __future__ import annotations

from pathlib import Path

from ._common import add_driver_args, add_json, driver_coefficients, float_list, id_list

_KINDS = ("trajectories", "ring", "sweep", "grid", "size", "poles", "chains")
_COMPUTED = ("poles", "chains")  # drawn from driver options, not from a file


def register(sub):
    p = sub.add_parser("plot", help="figures from result files (PNG; PDF/SVG by extension)",
                       description="Draw a figure from a result file: trajectories/ring of a "
                                   "run file, sweep comparison of a sweep file, class map of a "
                                   "formation-grid file, J2 against n of a size-study file; "
                                   "'poles' computes the pole map of several formations "
                                   "(default platoon and uniform) and 'chains' the marginal "
                                   "gains of the submodularity chain test, from driver "
                                   "options.")
    p.add_argument("kind", choices=_KINDS, help="which figure")
    p.add_argument("file", nargs="?", default=None,
                   help="result file (not for 'poles' and 'chains')")
    p.add_argument("-o", "--output", default=None,
                   help="figure file (.png, .pdf, .svg; default FILE-KIND.png)")
    p.add_argument("--force", action="store_true", help="overwrite an existing figure")
    p.add_argument("--time", type=float, default=None, help="ring: snapshot time [s]")
    p.add_argument("--animate", default=None, metavar="MOVIE",
                   help="ring: also write an animation (.gif with Pillow, .mp4 with ffmpeg)")
    p.add_argument("--n", type=int, default=12, help="poles, chains: ring size (default 12)")
    p.add_argument("--k", type=int, default=3,
                   help="poles: number of AVs of the default platoon and uniform (default 3)")
    p.add_argument("--avs", type=id_list, action="append", default=None,
                   help="poles: a formation to draw (repeat for several), e.g. --avs 1,2,3 "
                        "--avs 1,5,9")
    p.add_argument("--acc", type=float_list(2, "--acc"), default=None, metavar="KS,KV",
                   help="poles, chains: ACC loop / J1 instead of the cooperative H2 loop / J2")
    p.add_argument("--gamma", type=float_list(None, "--gamma"), default=None,
                   help="poles, chains: weights (default 0.03,0.15,0.1; with --acc "
                        "0.01,0.05)")
    p.add_argument("--chains", type=int, default=20, help="chains: random chains (default 20)")
    p.add_argument("--seed", type=int, default=0, help="chains: seed (default 0)")
    add_driver_args(p)
    add_json(p)
    p.set_defaults(func=run)


def _output(args, default_stem):
    from ..io.atomic import check_output

    path = Path(args.output) if args.output else Path(f"{default_stem}-{args.kind}.png")
    return check_output(path, args.force)


def run(args):
    from .. import plot
    from ..errors import ParameterError

    if args.kind not in _COMPUTED and args.file is None:
        raise ParameterError(f"'ringsim plot {args.kind}' needs a result FILE")
    if args.kind in _COMPUTED and args.file is not None:
        raise ParameterError(f"'ringsim plot {args.kind}' is computed from driver options; "
                             f"it takes no FILE (got {args.file!r})")
    stem = str(Path(args.file).with_suffix("")) if args.file else "ringsim"
    out = _output(args, stem)
    written = {}
    if args.kind in ("trajectories", "ring"):
        from ..sim.runfile import read_run

        run_ = read_run(args.file)
        fig = plot.trajectories(run_) if args.kind == "trajectories" else \
            plot.ring_snapshot(run_, time=args.time)
        if args.animate:
            from ..io.atomic import check_output

            check_output(args.animate, args.force)
            written["animation"] = str(plot.animate_ring(run_, args.animate))
    elif args.kind == "sweep":
        from ..sweep.sweepfile import read_sweep

        table, avs, x = plot.sweep_table_for_plot(read_sweep(args.file))
        fig = plot.sweep_comparison(table, avs=avs, x=x)
    elif args.kind == "grid":
        from ..design.studyfiles import read_formation_grid

        fig = plot.grid_classes(read_formation_grid(args.file))
    elif args.kind == "size":
        from ..design.studyfiles import read_size_study

        fig = plot.size_study(read_size_study(args.file))
    elif args.kind == "poles":
        fig = _poles_figure(args)
    else:
        fig = _chains_figure(args)
    written["figure"] = str(plot.save(fig, out))
    return written


def _poles_figure(args):
    from .. import plot
    from ..model.formation import platoon, uniform
    from ..design import MixedRing, acc_performance, cooperative_gain

    coeffs, _ = driver_coefficients(args)
    formations = args.avs or [f.avs for f in (platoon(args.n, args.k), uniform(args.n, args.k))]
    results = []
    for avs in formations:
        ring = MixedRing(args.n, avs, *coeffs)
        if args.acc:
            results.append(acc_performance(ring, *args.acc, gamma=args.gamma or (0.01, 0.05)))
        else:
            results.append(cooperative_gain(ring, args.gamma or (0.03, 0.15, 0.1)))
    return plot.pole_map(results)


def _chains_figure(args):
    from .. import plot
    from ..design import SetFunction, chain_test

    coeffs, _ = driver_coefficients(args)
    if args.acc:
        f = SetFunction(args.n, *coeffs, objective="J1", gamma=args.gamma, ks=args.acc[0],
                        kv=args.acc[1])
    else:
        f = SetFunction(args.n, *coeffs, objective="J2", gamma=args.gamma)
    return plot.marginal_gains(chain_test(f, n_chains=args.chains, seed=args.seed))
