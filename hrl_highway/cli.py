"""Command-line interface of hrl-highway.

    hrl-highway train-all [--profile default] [--run-dir runs] [--force] [--seed N] [--set STAGE.KEY=VALUE ...]
    hrl-highway train STAGE [--profile default] [--run-dir runs] [--force] [--seed N] [--set STAGE.KEY=VALUE ...]
    hrl-highway bench-env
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
from pathlib import Path

from hrl_highway import __version__
from hrl_highway.agents.vec_env import VEC_ENV_LAYOUTS
from hrl_highway.benchmarks import simulation, training
from hrl_highway.config import STAGES, available_profiles, load_config, profiles_dir
from hrl_highway.curves import add_curves_parser
from hrl_highway.evaluation import add_eval_parser, add_noise_parser, terminal_width
from hrl_highway.pipeline import summary_table, train_all, train_stage
from hrl_highway.report import add_report_parser
from hrl_highway.run_folder import display_path
from hrl_highway.shipping import export_run
from hrl_highway.sweep import add_sweep_parser
from hrl_highway.tune import add_tune_parser
from hrl_highway.video import add_video_parser


def _pipeline_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--profile", default="default",
                        help="profile name in configs/ (default, paper, smoke) or a path to a YAML file")
    parser.add_argument("--run-dir", type=Path, default=Path("runs"), help="run folder (default: runs)")
    parser.add_argument("--force", action="store_true", help="retrain finished stages (old folders are kept aside)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument("--seed", type=int, default=None, metavar="N", help="seed of the run (default: the profile's)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="STAGE.KEY=VALUE",
                        help="override a setting of the profile, VALUE read as YAML and checked like the profile "
                             "(e.g. master.total_timesteps=1000, master.env_config.mask=lanes, "
                             "flat.hyperparams.gamma=0.995); repeatable; recorded in each stage's config.yaml")


def _load_config(args: argparse.Namespace):
    return load_config(args.profile, overrides=args.overrides, seed=args.seed)


def _train_all(args: argparse.Namespace) -> int:
    train_all(_load_config(args), args.run_dir, force=args.force, progress=not args.no_progress,
              command=args.command_line)
    return 0


def _train(args: argparse.Namespace) -> int:
    config = _load_config(args)
    record = train_stage(config.stages[args.stage], config, args.run_dir, force=args.force,
                         progress=not args.no_progress, command=args.command_line)
    print(summary_table({args.stage: record}, terminal_width()))
    return 0


def _export_pretrained(args: argparse.Namespace) -> int:
    print(export_run(args.run_dir))
    return 0


def _bench_env(args: argparse.Namespace) -> int:
    simulation.run(steps=args.steps, stock_steps=args.stock_steps, noise_scale=args.noise_scale,
                  stage_steps=args.stage_steps, master_decisions=args.master_decisions, n_envs=args.n_envs,
                  stages=args.stages)
    return 0


def _bench_train(args: argparse.Namespace) -> int:
    training.run_training(stages=args.stages, layouts=args.layouts, total_timesteps=args.timesteps,
                           master_timesteps=args.master_timesteps, shipped_start=not args.no_shipped_start,
                           n_workers=args.n_workers)
    return 0


def build_parser() -> argparse.ArgumentParser:
    profiles = ", ".join(available_profiles()) or "none found"
    parser = argparse.ArgumentParser(
        prog="hrl-highway", description="Hierarchical RL for highway driving decisions.",
        epilog=f"profiles of train-all and train (--profile NAME): {profiles}, in {display_path(profiles_dir())}; "
               "--profile also takes a path to a YAML file. Each command's options: hrl-highway COMMAND --help.")
    parser.add_argument("--version", action="version", version=f"hrl-highway {__version__}")
    commands = parser.add_subparsers(dest="command", required=True)
    train_all = commands.add_parser("train-all", help="train every stage in order, evaluate, print a summary")
    _pipeline_args(train_all)
    train_all.set_defaults(func=_train_all)
    train = commands.add_parser("train", help="train one stage (its prerequisites must be finished)")
    train.add_argument("stage", choices=list(STAGES))
    _pipeline_args(train)
    train.set_defaults(func=_train)
    export = commands.add_parser("export-pretrained",
                                 help="copy a finished run's policies into the package (hrl_highway/pretrained)")
    export.add_argument("--run-dir", type=Path, default=Path("runs"), help="the finished run (default: runs)")
    export.set_defaults(func=_export_pretrained)
    bench = commands.add_parser("bench-env", help="steps/s of every scenario against stock highway-env")
    bench.add_argument("--steps", type=int, default=20_000, help="steps per scenario (default 20000)")
    bench.add_argument("--stock-steps", type=int, default=2_000, help="steps of stock highway-v0 (default 2000)")
    bench.add_argument("--noise-scale", type=float, default=1.0, help="M of the scenarios (default 1)")
    bench.add_argument("--stage-steps", type=int, default=4_000,
                       help="learner steps per training env and layout (default 4000)")
    bench.add_argument("--master-decisions", type=int, default=400, help="master decisions per layout (default 400)")
    bench.add_argument("--n-envs", type=int, default=16, help="envs of a worker's block (default 16)")
    bench.add_argument("--stages", nargs="+", default=list(simulation.BENCH_STAGES),
                       choices=list(simulation.BENCH_STAGES),
                       help="training envs to measure (default: all)")
    bench.set_defaults(func=_bench_env)
    bench_train = commands.add_parser("bench-train", help="training throughput of each stage's learner beside plain "
                                                          "SB3 A2C on the same vec env")
    bench_train.add_argument("--stages", nargs="+", default=list(training.TRAIN_BENCH_STAGES),
                             choices=list(simulation.BENCH_STAGES),
                             help=f"stages (default: {' '.join(training.TRAIN_BENCH_STAGES)})")
    bench_train.add_argument("--layouts", nargs="+", default=["multi", "batched"], choices=list(VEC_ENV_LAYOUTS),
                             help="vec-env layouts (default: multi batched)")
    bench_train.add_argument("--timesteps", type=int, default=16_000,
                             help="timed learner steps of a maneuver stage (default 16000)")
    bench_train.add_argument("--master-timesteps", type=int, default=4_096,
                             help="timed decisions of the master (default 4096)")
    bench_train.add_argument("--n-workers", type=int, default=None,
                             help="blocks of the multi and batched layouts (default: one per core)")
    bench_train.add_argument("--no-shipped-start", action="store_true",
                             help="skip the lane changes continuing from their shipped networks (late training's load)")
    bench_train.set_defaults(func=_bench_train)

    for add in (add_eval_parser, add_noise_parser, add_video_parser, add_curves_parser, add_report_parser,
                add_tune_parser, add_sweep_parser):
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
