"""Command-line interface of hrl-highway.

    hrl-highway train-all [--profile default] [--run-dir runs] [--workers 1] [--force] [--seed N] [--set STAGE.KEY=VALUE ...]
    hrl-highway train STAGE [--profile default] [--run-dir runs] [--force] [--seed N] [--set STAGE.KEY=VALUE ...]
    hrl-highway bench-env | bench-train | bench-floor | bench-layouts --env-id ID | bench-inference
    hrl-highway fingerprint [--stages ...] [--layouts multi:1 batched:8] [--steps N] [--seed 123]
    hrl-highway eval [--run-dir DIR] [--tasks 20] [--protocols paper,random] [--out eval]
    hrl-highway video [--policy hrl] [--run-dir DIR | --stand-ins] [--episodes 2] [--out videos]
    hrl-highway noise [--run-dir DIR] [--scales 0,1,...,10] [--episodes 10] [--out eval]
    hrl-highway report [--run-dir DIR] [--out report] [--refresh]
    hrl-highway curves [--out runs/curves] [--seeds 3] [--epochs 4] [--stages ...] [--figure PATH]
    hrl-highway tune STAGE [--profile default] [--run-dir runs] [--trials 20] [--sampler tpe] [--pruner median]
    hrl-highway sweep [--seeds 0,1,2] [--profiles default,paper] [--out runs/sweep] [--stages ...]
    (curves, tune, sweep: [--ray-address ADDRESS | --serial] [--cpus-per-run 1])
"""

from __future__ import annotations

import argparse
import shlex
import sys

from hrl_highway import __version__
from hrl_highway.benchmarks.fingerprint import add_fingerprint_parser
from hrl_highway.benchmarks.inference import add_bench_inference_parser
from hrl_highway.benchmarks.learner_floor import add_bench_floor_parser
from hrl_highway.benchmarks.simulation import add_bench_env_parser
from hrl_highway.benchmarks.training import add_bench_layouts_parser, add_bench_train_parser
from hrl_highway.config import available_profiles, profiles_dir
from hrl_highway.curves import add_curves_parser
from hrl_highway.evaluation import add_eval_parser
from hrl_highway.noise import add_noise_parser
from hrl_highway.pipeline import add_train_parsers
from hrl_highway.report import add_report_parser
from hrl_highway.run_folder import display_path
from hrl_highway.shipping import add_export_parser
from hrl_highway.sweep import add_sweep_parser
from hrl_highway.tune import add_tune_parser
from hrl_highway.video import add_video_parser

#: every command, in the order of ``--help``: each module that owns a command group adds its parsers (its arguments and
#: the function it runs, ``args.func``)
COMMANDS = (add_train_parsers, add_export_parser, add_bench_env_parser, add_bench_train_parser, add_bench_floor_parser, add_bench_layouts_parser,
            add_bench_inference_parser, add_fingerprint_parser, add_eval_parser, add_noise_parser, add_video_parser, add_curves_parser, add_report_parser, add_tune_parser, add_sweep_parser)


def build_parser() -> argparse.ArgumentParser:
    profiles = ", ".join(available_profiles()) or "none found"
    parser = argparse.ArgumentParser(
        prog="hrl-highway", description="Hierarchical RL for highway driving decisions.",
        epilog=f"profiles of train-all and train (--profile NAME): {profiles}, in {display_path(profiles_dir())}; "
               "--profile also takes a path to a YAML file. Each command's options: hrl-highway COMMAND --help.")
    parser.add_argument("--version", action="version", version=f"hrl-highway {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    args.command_line = shlex.join(["hrl-highway", *argv])
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("interrupted: run the command again to continue (a training stage resumes from its last "
              "checkpoint; finished curve runs are kept)", file=sys.stderr)
        return 130
    except (ValueError, OSError, RuntimeError) as error:  # OSError: FileNotFoundError, NotADirectoryError...
        print(f"hrl-highway: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
