"""`python -m dgmrl_sumo <command>` (also the `dgmrl` console script)."""
from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path

from dgmrl_sumo.errors import UserInputError

EXIT_USER_ERROR = 2


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2)."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message}\n")


def _cmd_scenarios(args) -> int:
    from dgmrl_sumo.scenarios.catalogue import format_table, load_catalogue

    print(format_table(load_catalogue(args.catalogue, check_files=False)))
    return 0


def _cmd_validate(args) -> int:
    from dgmrl_sumo.scenarios.validate import main_validate

    return main_validate(args.files, net=args.net)


def _cmd_nets(args) -> int:
    from dgmrl_sumo.paths import display
    from dgmrl_sumo.scenarios.netconvert import build_networks

    for path in build_networks(names=args.names or None):
        print(f"wrote {display(path)}")
    return 0


def _cmd_bench_env(args) -> int:
    from dgmrl_sumo.envs.bench import bench_env

    result = bench_env(args.scenario, steps=args.steps, workers=args.workers, seed=args.seed)
    print(json.dumps(result))
    return 0


def _cmd_render(args) -> int:
    from dgmrl_sumo.render import render_episode

    path = render_episode(scenario=args.scenario, policy=args.policy, run=args.run, out=args.out,
                          seed=args.seed, split=args.split, max_steps=args.max_steps)
    print(f"wrote {path}")
    return 0


def _cmd_demos(args) -> int:
    from dgmrl_sumo.expert.demos import record_demos
    from dgmrl_sumo.paths import display
    from dgmrl_sumo.pipeline import demos_path

    out = args.out or demos_path(args.scenario)
    if args.driver == "human":
        from dgmrl_sumo.expert.human import record_human_demos

        info = record_human_demos(args.scenario, args.episodes, out, seed=args.seed)
        print(f"wrote {display(out)}: {info['episodes']} successful human episodes")
        return 0
    info = record_demos(args.scenario, args.episodes, out, seed=args.seed, driver=args.driver,
                        progress=not args.quiet)
    print(f"wrote {display(out)}: {info['episodes']} successful episodes of {info['attempts']} tried, "
          f"{info['transitions']} (observation, action) pairs")
    return 0


def _cmd_prior(args) -> int:
    from dgmrl_sumo.config import load_config, parse_set
    from dgmrl_sumo.paths import display
    from dgmrl_sumo.pipeline import ensure_prior
    from dgmrl_sumo.rollout import iter_episodes, summarise

    overrides = parse_set(args.set or [])
    overrides["scenario"] = args.scenario
    overrides["seed"] = args.seed
    config = load_config(args.algo, overrides)
    import torch

    torch.set_num_threads(int(config["torch_threads"]))
    _, path, metrics = ensure_prior(config, device="cpu", progress=not args.quiet)
    result = {"prior": display(path), "train_nll": metrics.get("train_nll"), "heldout_nll": metrics.get("val_nll")}
    if args.episodes > 0:
        seeds = list(range(args.episodes))
        episodes = list(iter_episodes(args.scenario, {"prior": str(path)}, seeds, workers=args.workers,
                                      env_kwargs={"split": "test"}))
        result.update({f"prior_{k}": v for k, v in summarise(episodes).items()})
    print(json.dumps(result))
    return 0


def _cmd_train(args) -> int:
    from dgmrl_sumo.train import main_train

    return main_train(args)


def _lazy(module: str, func: str) -> Callable:
    """A command whose code is imported only when it runs (keeps start-up fast)."""

    def run(args) -> int:
        mod = __import__(module, fromlist=[func])
        return getattr(mod, func)(args)

    return run


def _cmd_plot(args) -> int:
    from dgmrl_sumo.paths import display
    from dgmrl_sumo.plot import plot_curves

    roots = [Path(r) for r in args.runs] if args.runs else None
    for path in plot_curves(roots, Path(args.out) if args.out else None):
        print(f"wrote {display(path)}")
    return 0


def _cmd_calibrate(args) -> int:
    from dgmrl_sumo.calibrate import calibrate, format_rows

    rows = calibrate(args.scenarios, args.drivers, episodes=args.episodes, workers=args.workers,
                     progress=not args.quiet)
    print(format_rows(rows))
    print(json.dumps(rows))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="dgmrl", description="DGMRL driving decisions on SUMO")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("scenarios", help="print the scenario catalogue")
    p.add_argument("--catalogue", default=None, help="a scenarios.yaml (default experiments/scenarios.yaml)")
    p.set_defaults(func=_cmd_scenarios)

    p = sub.add_parser("validate", help="check .net.xml, .rou.xml and scenario yaml files")
    p.add_argument("files", nargs="+")
    p.add_argument("--net", default=None, help="network to check route files against")
    p.set_defaults(func=_cmd_validate)

    p = sub.add_parser("nets", help="regenerate networks/*.net.xml with netconvert")
    p.add_argument("names", nargs="*", help="only these networks (default: all)")
    p.set_defaults(func=_cmd_nets)

    p = sub.add_parser("demos", help="record expert demonstrations")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--driver", default="expert", help="expert (SUMO's driver) or human (keyboard, needs pygame)")
    p.add_argument("--out", default=None, help="default data/<scenario>/demos_expert.npz")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_demos)

    p = sub.add_parser("prior", help="fit the imitative expert prior (K-member ensemble) on demonstrations")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--algo", default="dgmrl", help="whose encoder the prior uses (dgmrl, eprl, ...)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=20, help="test episodes driven by the prior (0: skip)")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override, e.g. prior.epochs=20")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_prior)

    p = sub.add_parser("train", help="train a method on a scenario")
    p.add_argument("--scenario", default=None)
    p.add_argument("--algo", default="dgmrl")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--steps", type=int, default=None, help="total environment steps")
    p.add_argument("--out", default=None, help="run folder (default runs/<scenario>/<algo>/seed<k>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from checkpoints/last.pt")
    p.add_argument("--device", default=None, help="auto | cpu | cuda")
    p.add_argument("--config", default=None, help="an extra yaml overlaid on the method's")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override, e.g. sac.batch_size=64")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("evaluate", help="evaluate a run's best checkpoint on held-out test traffic")
    p.add_argument("--run", required=True, help="a training run folder")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--seed", type=int, default=0, help="first episode seed (episode i uses seed + i)")
    p.add_argument("--scenario", default=None, help="default: the run's scenario")
    p.add_argument("--fresh", action="store_true", help="do not reuse an eval.csv of the same checkpoint")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_lazy("dgmrl_sumo.evaluate", "main_evaluate"))

    p = sub.add_parser("bench", help="success table of every trained run + reference drivers")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--runs", action="append", help="folders to search (default runs/ and checkpoints/)")
    p.add_argument("--out", default=None, help="default results/")
    p.add_argument("--no-reference", action="store_true", help="skip the expert/constant_speed rows")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_lazy("dgmrl_sumo.bench", "main_bench"))

    p = sub.add_parser("plot", help="training curves (success rate over the last 20 episodes)")
    p.add_argument("--runs", action="append", help="folders to search (default runs/ and checkpoints/)")
    p.add_argument("--out", default=None, help="default results/")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("calibrate", help="success/collision/timeout of the reference drivers")
    p.add_argument("--scenarios", nargs="+", default=["left_turn", "roundabout_easy", "roundabout_medium",
                                                        "roundabout_hard"])
    p.add_argument("--drivers", nargs="+", default=["expert", "constant_speed", "random"])
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser("bench-train", help="training throughput (JSON)")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--algo", default="dgmrl")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--device", default="cpu", help="cpu | cuda | auto")
    p.add_argument("--n-envs", type=int, default=None)
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf", "main_bench_train"))

    p = sub.add_parser("perf", help="bench-env and bench-train, one JSON object")
    p.add_argument("--env-steps", type=int, default=3000)
    p.add_argument("--train-steps", type=int, default=300)
    p.set_defaults(func=_lazy("dgmrl_sumo.perf", "main_perf"))

    p = sub.add_parser("bench-env", help="environment throughput (JSON)")
    p.add_argument("--scenario", default="roundabout_medium")
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_bench_env)

    p = sub.add_parser("render", help="write a GIF of one episode")
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--policy", default="expert", help="expert | constant_speed | random (or --run DIR)")
    p.add_argument("--run", default=None, help="a training run folder: drive its best checkpoint")
    p.add_argument("--out", default="episode.gif")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--split", default="test", choices=["train", "test"])
    p.add_argument("--max-steps", type=int, default=None)
    p.set_defaults(func=_cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserInputError as exc:
        print(str(exc).replace("\n", " "), file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
