"""``sb3-humanaware``: train, run (train + eval + plots), eval, table, plot, video and sweep.

See ``sb3-humanaware <command> --help``.
"""
from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path
from typing import Any

from humanaware_envs.preferences import PREFERENCE_SETTINGS

from sb3_humanaware.configs import ALGORITHMS, ConfigError
from sb3_humanaware.evaluation import describe_protocol, summary_markdown
from sb3_humanaware.files import write_atomically
from sb3_humanaware.runs import RunSpec, evaluate_run, load_run_model, read_spec, run_human, train_run


def _params(pairs: list[str]) -> dict[str, Any]:
    """``key:value`` pairs, values read as Python literals (``utility:False``, ``merge_ratio:0.1``)."""
    params = {}
    for pair in pairs:
        key, sep, value = pair.partition(":")
        if not sep or not key:
            raise ConfigError(f"bad parameter {pair!r}; write key:value, e.g. merge_ratio:0.1")
        try:
            params[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            params[key] = value
    return params


def _run_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--algo", required=True, choices=sorted(ALGORITHMS))
    parser.add_argument("--env", default="humanaware/FeedingSawyer-v0", help="env id (default: %(default)s)")
    parser.add_argument("--setting", default="setting1", choices=sorted(PREFERENCE_SETTINGS))
    parser.add_argument("--timesteps", type=int, default=500_000)
    parser.add_argument("--config", help="hyperparameter YAML (default: the packaged zoo_configs/<algo>.yml)")
    parser.add_argument("--name", default="", help="the method's label in tables and plots (default: the algo)")
    parser.add_argument("--params", nargs="*", default=[], metavar="KEY:VALUE", help="hyperparameter overrides")
    parser.add_argument("--runs", default="runs", help="root folder of all runs (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--save-freq", type=int, default=50_000, help="checkpoint every N steps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


_DETERMINISTIC_HELP = ("the robot's mean action, for every algorithm (default: sampled from the policy, as the paper; "
                       "TD3 and MADDPG act without exploration noise either way)")


def _spec(args: argparse.Namespace, seed: int) -> RunSpec:
    return RunSpec(algo=args.algo, env=args.env, setting=args.setting, seed=seed, timesteps=args.timesteps,
                   name=args.name, params=_params(args.params), config=args.config)


def _train(args: argparse.Namespace) -> None:
    folder = train_run(_spec(args, args.seed), args.runs, save_freq=args.save_freq, progress=not args.no_progress)
    print(f"run folder: {folder}")


def _run(args: argparse.Namespace) -> None:
    from sb3_humanaware import plots

    folder = train_run(_spec(args, args.seed), args.runs, save_freq=args.save_freq, progress=not args.no_progress)
    record = evaluate_run(folder, episodes=args.episodes, deterministic=args.deterministic)
    print(f"\n{args.algo} on {args.env} ({args.setting}), {describe_protocol(record['protocol'])}:\n")
    print(summary_markdown(record["summary"]))
    print(f"learning curves: {plots.learning_curves(folder, folder / 'curves.png')}")
    if args.algo == "humanaware_ppo" and _params(args.params).get("utility", True):
        print(f"preference estimate: {plots.weight_trajectory(folder, folder / 'weights.png')}")


def _eval(args: argparse.Namespace) -> None:
    record = evaluate_run(args.run, episodes=args.episodes, human=args.human, seed=args.seed,
                          deterministic=args.deterministic)
    table = summary_markdown(record["summary"])
    spec = read_spec(args.run)
    print(f"{spec.label} on {spec.env} ({spec.setting}, seed {spec.seed}), {describe_protocol(record['protocol'])}:\n")
    print(table)
    if args.markdown:
        write_atomically(args.markdown, table)
    if args.csv:
        write_atomically(args.csv, (Path(args.run) / "eval_episodes.csv").read_text())


def _table(args: argparse.Namespace) -> None:
    from sb3_humanaware.tables import collect, make_table

    text = make_table(args.table, collect(args.runs), strict=args.strict)
    print(text)
    if args.out:
        write_atomically(args.out, text)


def _plot(args: argparse.Namespace) -> None:
    from sb3_humanaware import plots

    if args.weights:
        print(plots.weight_trajectory(args.weights, args.out))
    else:
        print(plots.learning_curves(args.runs, args.out, env=args.env, setting=args.setting))


def _video(args: argparse.Namespace) -> None:
    from sb3_humanaware.videos import record

    spec = read_spec(args.run)
    model = load_run_model(Path(args.run))
    print(record(model, spec.env, spec.setting, run_human(Path(args.run), model, args.human), args.out,
                 episodes=args.episodes, seed=args.seed))


def _sweep(args: argparse.Namespace) -> None:
    from sb3_humanaware.sweep import grid, sweep

    specs = grid(args.algos, args.envs, args.settings, args.seeds, args.timesteps, _params(args.params), args.name)
    for result in sweep(specs, args.runs, episodes=args.episodes, address=args.address, num_cpus=args.num_cpus):
        success, reward = result["summary"]["success"][0], result["summary"]["human_reward"][0]
        print(f"{result['folder']}: success {success:.2f}, human reward {reward:.1f}")


def parser() -> argparse.ArgumentParser:
    main = argparse.ArgumentParser(prog="sb3-humanaware", description=__doc__)
    commands = main.add_subparsers(dest="command", required=True)

    train = commands.add_parser("train", help="train one run through rl_zoo3 (resumes an interrupted one)")
    _run_arguments(train)
    train.set_defaults(handler=_train)

    run = commands.add_parser("run", help="train, evaluate and plot one run (the README's main job)")
    _run_arguments(run)
    run.add_argument("--episodes", type=int, default=20, help="evaluation episodes")
    run.add_argument("--deterministic", action="store_true", help=_DETERMINISTIC_HELP)
    run.set_defaults(handler=_run)

    evaluate = commands.add_parser("eval", help="evaluate a run's final model: the paper's columns, mean ± 95%% CI")
    evaluate.add_argument("run", help="a run folder (printed by train)")
    evaluate.add_argument("--episodes", type=int, default=20)
    evaluate.add_argument("--human", default="co-trained", help="co-trained (saved with the run), scripted, still, frozen:<path>")
    evaluate.add_argument("--seed", type=int, default=1000, help="seed of the first episode (then +1, …)")
    evaluate.add_argument("--deterministic", action="store_true", help=_DETERMINISTIC_HELP)
    evaluate.add_argument("--csv", help="write the per-episode metrics here")
    evaluate.add_argument("--markdown", help="write the summary table here")
    evaluate.set_defaults(handler=_eval)

    table = commands.add_parser("table", help="the paper's tables 1-5 from evaluated runs")
    table.add_argument("--runs", default="runs")
    table.add_argument("--table", type=int, default=1, choices=range(1, 6))
    table.add_argument("--out", help="write the Markdown here")
    table.add_argument("--strict", action="store_true",
                       help="refuse rows that lack a preference setting or hold different seeds per setting "
                            "(default: mark them with !)")
    table.set_defaults(handler=_table)

    plot = commands.add_parser("plot", help="learning curves of the runs, or a run's preference-estimate trajectory")
    plot.add_argument("--runs", default="runs")
    plot.add_argument("--env")
    plot.add_argument("--setting")
    plot.add_argument("--weights", metavar="RUN", help="plot this HumanAwarePPO run's ŵ trajectory instead")
    plot.add_argument("--out", required=True, help="PNG file")
    plot.set_defaults(handler=_plot)

    video = commands.add_parser("video", help="render episodes of a run's final model to MP4 or GIF")
    video.add_argument("run")
    video.add_argument("--out", required=True, help="file ending in .mp4 or .gif")
    video.add_argument("--episodes", type=int, default=1)
    video.add_argument("--human", default="co-trained")
    video.add_argument("--seed", type=int, default=1000)
    video.set_defaults(handler=_video)

    sweep = commands.add_parser("sweep", help="a grid of train + eval jobs on Ray")
    sweep.add_argument("--algos", nargs="+", required=True, choices=sorted(ALGORITHMS))
    sweep.add_argument("--envs", nargs="+", default=["humanaware/FeedingSawyer-v0"])
    sweep.add_argument("--settings", nargs="+", default=["setting1"], choices=sorted(PREFERENCE_SETTINGS))
    sweep.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    sweep.add_argument("--timesteps", type=int, default=500_000)
    sweep.add_argument("--params", nargs="*", default=[], metavar="KEY:VALUE")
    sweep.add_argument("--name", default="")
    sweep.add_argument("--episodes", type=int, default=20)
    sweep.add_argument("--runs", default="runs")
    sweep.add_argument("--address", help="an existing Ray cluster (default: start a local Ray for this call)")
    sweep.add_argument("--num-cpus", type=int, help="CPUs of the local Ray (default: all)")
    sweep.set_defaults(handler=_sweep)
    return main


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    try:
        args.handler(args)
    except (ConfigError, FileNotFoundError, ValueError) as error:
        sys.exit(f"sb3-humanaware {args.command}: {error}")


if __name__ == "__main__":
    main()
