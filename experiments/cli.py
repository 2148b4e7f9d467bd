"""``testbench`` command line (also ``python -m experiments``)."""

from __future__ import annotations

import argparse
import sys


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from exc
    if value < 4:
        raise argparse.ArgumentTypeError(f"must be at least 4, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="testbench",
        description="Vehicle-dynamics estimation and control testbench built on the transient "
                    "tyre models of Romano, Bruzelius and Jacobson (VSD 2024).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    ab = sub.add_parser("abs", help="straight-line emergency stop with ABS (the main job)")
    ab.add_argument("--road", default="dry", choices=["dry", "wet", "snow", "ice", "mu-jump"])
    ab.add_argument("--controller", default="rule", choices=["rule", "pi", "none"])
    ab.add_argument("--tyre", default="lumped", choices=["lumped", "distributed", "magic-formula"])
    ab.add_argument("--speed", type=float, default=30.0,
                    help="initial speed V0 in m/s (default: %(default)s)")
    ab.add_argument("--out", default="results/abs", help="output folder (default: %(default)s)")

    pf = sub.add_parser("paper-figures", help="regenerate the situations of Figs. 2-8 of the paper")
    pf.add_argument("--out", default="results/paper-figures", help="output folder (default: %(default)s)")
    pf.add_argument("--cells", type=_positive_int, default=200,
                    help="cells over the contact length (default: %(default)s)")
    pf.add_argument("--contact-lengths", type=float, default=8.0,
                    help="simulated distance in contact lengths 2a (default: %(default)s)")

    tc = sub.add_parser("tyre-curves", help="steady Fx, Fy, Mz versus slip for every tyre model")
    tc.add_argument("--out", default="results/tyre-curves", help="output folder")

    ct = sub.add_parser("compare-tyres",
                        help="transient battery, error table and frequency response vs the PDE tyre")
    ct.add_argument("--out", default="results/compare-tyres", help="output folder")
    ct.add_argument("--cells", type=_positive_int, default=100,
                    help="cells of the distributed reference (default: %(default)s)")
    ct.add_argument("--wavelengths", type=_positive_int, default=12,
                    help="path wavelengths of the frequency response, 0.25-20 contact lengths "
                         "(default: %(default)s)")

    bl = sub.add_parser("bench-lumped", help="benchmark: evaluation and simulation time of the lumped models")
    bl.add_argument("--out", default="results/bench-lumped", help="output folder")
    bl.add_argument("--repeat", type=_positive_int, default=15, help="timing repeats (median)")

    bv = sub.add_parser("bench-vehicle", help="benchmark: real-time factor of the plant simulation")
    bv.add_argument("--out", default="results/bench-vehicle", help="output folder")
    bv.add_argument("--repeat", type=_positive_int, default=5, help="timing repeats (median)")

    bd = sub.add_parser("bench-distributed",
                        help="benchmark: time, error and memory of the distributed solvers vs n_cells")
    bd.add_argument("--out", default="results/bench-distributed", help="output folder")
    bd.add_argument("--repeat", type=_positive_int, default=15, help="timing repeats (median)")
    bd.add_argument("--cells", type=_positive_int, nargs="+", default=[25, 50, 100, 200, 400, 800],
                    help="grid sizes to measure")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "abs":
        from . import abs_experiment

        try:
            sc = abs_experiment.AbsScenario(road=args.road, controller=args.controller,
                                            tyre=args.tyre, speed=args.speed)
        except ValueError as exc:
            print(f"testbench abs: {exc}", file=sys.stderr)
            return 2
        abs_experiment.run(sc, args.out)
        return 0
    if args.command == "paper-figures":
        from . import paper_figures

        if not args.contact_lengths > 3.0:
            print("testbench: --contact-lengths must exceed 3 (the last snapshot)", file=sys.stderr)
            return 2
        summary = paper_figures.run(args.out, n_cells=args.cells,
                                    contact_lengths=args.contact_lengths)
        print(f"[paper-figures] summary: {args.out}/summary.json")
        return 1 if summary["errors"] else 0
    if args.command == "tyre-curves":
        from . import tyre_comparison

        tyre_comparison.run_curves(args.out)
        print(f"[tyre-curves] wrote {args.out}/tyre_curves.png, .csv, .json")
        return 0
    if args.command == "compare-tyres":
        from . import tyre_comparison

        summary = tyre_comparison.run_compare(args.out, n_cells=args.cells,
                                              n_wavelengths=args.wavelengths)
        print(f"[compare-tyres] wrote {args.out}/error_table.md, .csv, battery.png, "
              "frequency_response.png")
        return 1 if summary["errors"] else 0
    if args.command == "bench-lumped":
        from . import bench_lumped

        bench_lumped.run(args.out, repeat=args.repeat)
        return 0
    if args.command == "bench-vehicle":
        from . import bench_vehicle

        bench_vehicle.run(args.out, repeat=args.repeat)
        return 0
    if args.command == "bench-distributed":
        from . import bench_distributed

        bench_distributed.run(args.out, cells=args.cells, repeat=args.repeat)
        return 0
    raise AssertionError(args.command)  # argparse rejects unknown commands


if __name__ == "__main__":
    raise SystemExit(main())
