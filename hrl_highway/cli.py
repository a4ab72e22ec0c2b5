"""Command-line interface: ``hrl-highway <command>``."""

from __future__ import annotations

import argparse
import sys


def _bench_env(args: argparse.Namespace) -> int:
    from hrl_highway.benchmark import run

    run(steps=args.steps, stock_steps=args.stock_steps, noise_scale=args.noise_scale)
    return 0


def _train_all(args: argparse.Namespace) -> int:
    print(
        "hrl-highway train-all: the training pipeline is not implemented yet "
        "(the environments are; see README). Nothing was trained.",
        file=sys.stderr,
    )
    return 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hrl-highway", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    bench = commands.add_parser("bench-env", help="steps/s of every scenario against stock highway-env")
    bench.add_argument("--steps", type=int, default=20_000, help="steps per scenario (default 20000)")
    bench.add_argument("--stock-steps", type=int, default=2_000, help="steps of stock highway-v0 (default 2000)")
    bench.add_argument("--noise-scale", type=float, default=1.0, help="M of the scenarios (default 1)")
    bench.set_defaults(func=_bench_env)
    train_all = commands.add_parser("train-all", help="train every policy of the paper (not implemented yet)")
    train_all.set_defaults(func=_train_all)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
