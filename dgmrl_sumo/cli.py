"""`python -m dgmrl_sumo <command>` (also the `dgmrl` console script)."""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version

from dgmrl_sumo import __version__
from dgmrl_sumo.core.config import available_algos
from dgmrl_sumo.core.errors import UserInputError, WorkerFailed
from dgmrl_sumo.core.paths import EXPERIMENTS_DIR
from dgmrl_sumo.drivers.reference import REFERENCE_DRIVERS
from dgmrl_sumo.scenarios.catalogue import scenario_names

EXIT_USER_ERROR = 2
EXIT_FAILED = 1
# What `train` (and so `make train`) runs without --algo: the best measured recipe, by the rule
# of docs/notebook/2026-12-18-recipe-screening.md, round 24 (the paper's method is --algo dgmrl).
DEFAULT_TRAIN_ALGO = "dgmrl_auto_gate"


class _HelpFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it has none or the help names it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if not action.option_strings or default in (None, False, argparse.SUPPRESS) or "default" in text:
            return text
        shown = " ".join(map(str, default)) if isinstance(default, (list, tuple)) else default
        return f"{text} (default: {shown})"


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (exit code 2) and defaults in the help."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # noqa: D401 - argparse API
        self.exit(EXIT_USER_ERROR, f"{self.prog}: error: {message}\n")


def _count(minimum: int = 1) -> Callable[[str], int]:
    """argparse type: an integer >= minimum (argparse names the option in the error)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def versions() -> str:
    """One line: this package's, torch's and SUMO's versions (no heavy imports)."""
    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    return f"dgmrl-sumo {__version__}, torch {installed('torch')}, SUMO {installed('eclipse-sumo')} " \
           f"(libsumo {installed('libsumo')})"


class _VersionAction(argparse.Action):
    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(versions())
        parser.exit(0)


def _known(kind: str) -> list[str]:
    """Names for help texts: catalogue scenarios, methods of experiments/, reference drivers."""
    try:
        if kind == "scenarios":
            return scenario_names()
        if kind == "methods":
            return available_algos()
    except UserInputError:  # a broken catalogue must not break --help; commands report it
        return []
    return list(REFERENCE_DRIVERS)


def _one_of(names: list[str]) -> str:
    return f"one of: {', '.join(names)}" if names else "none found"


def _lazy(module: str, func: str) -> Callable:
    """A command whose code is imported only when it runs (keeps start-up fast)."""

    def run(args) -> int:
        mod = __import__(module, fromlist=[func])
        return getattr(mod, func)(args)

    return run


def build_parser() -> argparse.ArgumentParser:
    scenarios, methods, drivers = _known("scenarios"), _known("methods"), _known("drivers")
    scenario_help, method_help = f"a scenario of the catalogue, {_one_of(scenarios)}", f"{_one_of(methods)}"
    parser = _Parser(prog="dgmrl", description="DGMRL driving decisions on SUMO")
    parser.add_argument("--version", action=_VersionAction, help="print the package, torch and SUMO versions")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    def command(name: str, text: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=text, description=text[0].upper() + text[1:] + ".")

    p = command("scenarios", "print the scenario catalogue")
    p.add_argument("--catalogue", default=None, metavar="YAML",
                   help="a scenarios.yaml (default: experiments/scenarios.yaml)")
    p.set_defaults(func=_lazy("dgmrl_sumo.scenarios.catalogue", "main_scenarios"))

    p = command("validate", "check .net.xml, .rou.xml and scenario yaml files")
    p.add_argument("files", nargs="+", metavar="FILE", help="files to check (.net.xml, .rou.xml, .yaml)")
    p.add_argument("--net", default=None, metavar="NET_XML",
                   help="network to check route files against (default: the net of the same name)")
    p.set_defaults(func=_lazy("dgmrl_sumo.scenarios.check", "main"))

    p = command("nets", "regenerate networks/*.net.xml with netconvert")
    p.add_argument("names", nargs="*", metavar="NAME", help="only these networks, e.g. left_turn (default: all)")
    p.set_defaults(func=_lazy("dgmrl_sumo.scenarios.netconvert", "main_nets"))

    p = command("demos", "record expert demonstrations")
    p.add_argument("--scenario", default="left_turn", help=scenario_help)
    p.add_argument("--episodes", type=_count(1), default=40, help="successful episodes to keep")
    p.add_argument("--seed", type=_count(0), default=0, help="reset seed of the first episode")
    p.add_argument("--driver", default="expert", choices=[*drivers, "human"],
                   help="who drives: a reference driver (expert is SUMO's own driver) or human (keyboard, "
                        "needs pygame)")
    p.add_argument("--out", default=None, metavar="NPZ", help="default: data/<scenario>/demos_expert.npz")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_lazy("dgmrl_sumo.training.prior_pipeline", "main_demos"))

    p = command("prior", "fit the imitative expert prior (K-member ensemble) on demonstrations")
    p.add_argument("--scenario", default="left_turn", help=scenario_help)
    p.add_argument("--algo", default="dgmrl", help=f"whose config's prior: section to use, {method_help}")
    p.add_argument("--seed", type=_count(0), default=None, help="the prior's seed (default: prior.seed, 0)")
    p.add_argument("--episodes", type=_count(0), default=20, help="test episodes driven by the prior (0: skip)")
    p.add_argument("--workers", type=_count(1), default=2, help="worker processes for those episodes")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="config override, e.g. prior.epochs=20 (repeatable; keys of experiments/defaults.yaml)")
    p.add_argument("--export", action="store_true",
                   help="also copy it to checkpoints/<scenario>/prior.pt, the committed default prior")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_lazy("dgmrl_sumo.training.prior_pipeline", "main_prior"))

    p = command("train", "train a method on a scenario")
    p.add_argument("--scenario", default=None, help=f"{scenario_help} (default: the method's, left_turn)")
    p.add_argument("--algo", default=DEFAULT_TRAIN_ALGO,
                   help=f"the method (experiments/<algo>.yaml; dgmrl: the paper's), {method_help}")
    p.add_argument("--seed", type=_count(0), default=None, help="random seed (default: the config's, 0)")
    p.add_argument("--steps", type=_count(1), default=None,
                   help="total environment steps (default: the config's total_steps)")
    p.add_argument("--out", default=None, metavar="DIR", help="run folder (default: runs/<scenario>/<algo>/seed<k>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from checkpoints/last.pt")
    p.add_argument("--device", default=None, choices=["auto", "cpu", "cuda"],
                   help="where the networks run (default: the config's, auto: cuda if available)")
    p.add_argument("--config", default=None, metavar="YAML", help="an extra yaml overlaid on the method's")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="config override, e.g. sac.batch_size=64 (repeatable; keys of experiments/defaults.yaml)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_lazy("dgmrl_sumo.training.launch", "main_train"))

    p = command("evaluate", "evaluate a run's best checkpoint (or a prior) on held-out test or validation traffic")
    p.add_argument("--run", metavar="DIR", help="a training run folder")
    p.add_argument("--prior", metavar="FILE", help="a prior.pt driving alone instead of a run (needs --scenario)")
    p.add_argument("--split", choices=("test", "val"), default="test",
                   help="held-out traffic: test (reporting) or val (choosing between variants)")
    p.add_argument("--episodes", type=_count(1), default=200, help="test episodes")
    p.add_argument("--workers", type=_count(1), default=2, help="worker processes")
    p.add_argument("--seed", type=_count(0), default=0, help="first episode seed (episode i uses seed + i)")
    p.add_argument("--scenario", default=None, help=f"{scenario_help} (default: the run's)")
    p.add_argument("--fresh", action="store_true",
                   help="run every episode again instead of reusing stored episodes of the same checkpoint")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_lazy("dgmrl_sumo.evaluation.evaluate", "main_evaluate"))

    p = command("export", "copy a run without optimiser state or replay buffer, with its stored evaluation")
    p.add_argument("--run", required=True, metavar="DIR", help="a training run folder")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="the folder to write (may be --run itself: rewrites its checkpoint slim)")
    p.set_defaults(func=_lazy("dgmrl_sumo.evaluation.evaluate", "main_export"))

    campaign_help = "also a campaign's runs (a yaml or a name in experiments/campaigns/), repeatable"
    p = command("bench", "success table of every trained run + reference drivers")
    p.add_argument("--episodes", type=_count(1), default=200, help="test episodes per run and driver")
    p.add_argument("--workers", type=_count(1), default=2, help="worker processes")
    p.add_argument("--runs", action="append", metavar="DIR",
                   help="folders to search, repeatable (default: runs/ and checkpoints/; with --shift, checkpoints/)")
    p.add_argument("--campaign", action="append", metavar="FILE", help=campaign_help)
    p.add_argument("--out", default=None, metavar="DIR", help="where bench.csv and bench.md go (default: results/)")
    p.add_argument("--no-reference", action="store_true", help="skip the reference rows (expert, constant_speed, each scenario's committed prior)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--shift", action="append", metavar="NAME",
                   help="the shift table instead: the runs under this distribution shift of --shifts (all: every "
                        "one), each cell paired with the run in distribution; repeatable; writes shift.{csv,md,png}")
    p.add_argument("--shifts", default=None, metavar="YAML",
                   help="the distribution shifts --shift names (default: experiments/shifts.yaml)")
    success_table, shift_table = _lazy("dgmrl_sumo.report.bench", "main_bench"), _lazy("dgmrl_sumo.report.shift", "main_shift")
    p.set_defaults(func=lambda args: (shift_table if args.shift else success_table)(args))

    p = command("plot", "training curves (success rate over the last 20 episodes)")
    p.add_argument("--runs", action="append", metavar="DIR",
                   help="folders to search, repeatable (default: runs/ and checkpoints/)")
    p.add_argument("--campaign", action="append", metavar="FILE", help=campaign_help)
    p.add_argument("--out", default=None, metavar="DIR", help="where the PNGs go (default: results/)")
    p.set_defaults(func=_lazy("dgmrl_sumo.report.plot", "main_plot"))

    p = command("campaign", "a grid of runs from one campaign file: run, status, export")
    steps = p.add_subparsers(dest="campaign_command", required=True, parser_class=_Parser, metavar="STEP")
    named = ", ".join(sorted(p.stem for p in (EXPERIMENTS_DIR / "campaigns").glob("*.yaml")))
    file_help = f"a campaign yaml, or the name of one in experiments/campaigns/ ({named})"
    storage_help = "where the run folders are (default: the file's storage, runs/campaigns/<name>)"
    only_help = ("only the runs whose name (scenario/method/seed<k>) matches this shell pattern, "
                 "e.g. 'roundabout_hard/*/*'; repeatable")
    c = steps.add_parser("run", help="train and evaluate every run that is not done; resumes interrupted runs",
                         description="Train every run that is not finished (an interrupted one resumes from its "
                                     "last.pt), evaluate every trained run not evaluated yet, skip the rest.")
    c.add_argument("file", metavar="FILE", help=file_help)
    c.add_argument("--parallel", type=_count(1), default=1, help="local backend: runs at a time")
    c.add_argument("--backend", default="local", choices=["local", "ray"], help="where the runs go")
    c.add_argument("--address", default=None, help="ray: the cluster (default: start a local one; 'auto': "
                                                   "the one `ray start` runs on this machine)")
    c.add_argument("--storage", default=None, metavar="DIR", help=storage_help + "; on a cluster, a shared folder")
    c.add_argument("--device", default=None, choices=["auto", "cpu", "cuda"], help="default: the file's")
    c.add_argument("--only", action="append", metavar="PATTERN", help=only_help)
    c.add_argument("--reproduce", action="store_true",
                   help="also train the runs done only as a committed export (checkpoints/), into the storage")
    c.set_defaults(func=_lazy("dgmrl_sumo.campaign.runner", "main_run"))
    c = steps.add_parser("status", help="a table of every run; also written as campaign_status.md beside the runs")
    c.add_argument("file", metavar="FILE", help=file_help)
    c.add_argument("--storage", default=None, metavar="DIR", help=storage_help)
    c.add_argument("--only", action="append", metavar="PATTERN", help=only_help)
    c.set_defaults(func=_lazy("dgmrl_sumo.campaign.runner", "main_status"))
    c = steps.add_parser("export", help="copy the done runs, small (no replay buffer or optimiser state), "
                                        "with their evaluation, into the file's committed folder")
    c.add_argument("file", metavar="FILE", help=file_help)
    c.add_argument("--storage", default=None, metavar="DIR", help=storage_help)
    c.add_argument("--to", default=None, metavar="DIR", help="default: the file's `committed:` folder (checkpoints/)")
    c.add_argument("--only", action="append", metavar="PATTERN", help=only_help)
    c.set_defaults(func=_lazy("dgmrl_sumo.campaign.runner", "main_export"))

    p = command("calibrate", "success/collision/timeout of the reference drivers")
    p.add_argument("--scenarios", nargs="+", default=scenarios or ["left_turn"], metavar="SCENARIO",
                   help=scenario_help.replace("a scenario", "scenarios"))
    p.add_argument("--drivers", nargs="+", default=["expert", "constant_speed", "random"], choices=drivers,
                   metavar="DRIVER", help=f"reference drivers, {_one_of(drivers)}")
    p.add_argument("--episodes", type=_count(1), default=100, help="test episodes per scenario and driver")
    p.add_argument("--workers", type=_count(1), default=2, help="worker processes")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=_lazy("dgmrl_sumo.report.calibrate", "main_calibrate"))

    p = command("bench-train", "training throughput (JSON)")
    p.add_argument("--scenario", default="left_turn", help=scenario_help)
    p.add_argument("--algo", default="dgmrl", help=method_help)
    p.add_argument("--steps", type=_count(1), default=300, help="environment steps timed")
    p.add_argument("--device", default="cpu", choices=["auto", "cpu", "cuda"], help="where the networks run")
    p.add_argument("--n-envs", type=_count(1), default=None, help="environment workers (default: the config's)")
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="config override (repeatable)")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf.train", "main_bench_train"))

    p = command("perf", "bench-env and bench-train, one JSON object")
    p.add_argument("--env-steps", type=_count(1), default=3000, help="steps of bench-env")
    p.add_argument("--train-steps", type=_count(1), default=300, help="steps of bench-train")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf.train", "main_perf"))

    p = command("roofline", "FLOPs and achieved GFLOP/s of the learner's updates beside an sgemm (JSON)")
    p.add_argument("--methods", nargs="+", default=None, metavar="METHOD",
                   help="sac_kl-family methods to measure (default: dgmrl, eprl, sac_lstm and the three ablations)")
    p.add_argument("--device", default="cpu", choices=["auto", "cpu", "cuda"], help="where the networks run")
    p.add_argument("--batch-size", type=_count(1), default=32, help="update batch size")
    p.add_argument("--threads", type=_count(1), default=2, help="torch threads")
    p.add_argument("--prior-members", type=_count(1), default=5, help="members of the expert prior (K)")
    p.add_argument("--calls", type=_count(1), default=10, help="timed calls per window")
    p.add_argument("--repeats", type=_count(1), default=3, help="windows; the best one counts")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf.roofline", "main_roofline"))

    p = command("gpu-check", "the CUDA path end to end: CUDA tests, bench-train, roofline, a training and its resume (JSON)")
    p.add_argument("--out", default=None, metavar="JSON", help="the report (default: results/gpu_check.json)")
    p.add_argument("--device", default="cuda", choices=["cuda", "cpu"],
                   help="cpu: the same steps on the CPU (a check of the check)")
    p.add_argument("--quick", action="store_true", help="tiny networks and few steps")
    p.add_argument("--budget", type=_count(60), default=450, help="seconds for all steps; one past them fails")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf.gpu_check", "main_gpu_check"))

    p = command("soak", "thousands of short episodes, one env and a vector env with workers killed (JSON)")
    p.add_argument("--scenario", default="roundabout_medium", help=scenario_help)
    p.add_argument("--episodes", type=_count(1), default=5000, help="episodes in each of the two parts")
    p.add_argument("--max-steps", type=_count(1), default=20, help="step cap of an episode (short: cheap episodes)")
    p.add_argument("--workers", type=_count(1), default=2, help="worker processes of the vector env")
    p.add_argument("--kill-every", type=_count(1), default=500,
                   help="vector steps between killing a worker (kill -9)")
    p.add_argument("--seed", type=_count(0), default=0, help="random seed of actions and resets")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf.soak", "main_soak"))

    p = command("bench-env", "environment throughput (JSON)")
    p.add_argument("--scenario", default="roundabout_medium", help=scenario_help)
    p.add_argument("--steps", type=_count(1), default=3000, help="environment steps timed")
    p.add_argument("--workers", type=_count(1), default=1, help="also time a vector env of this many workers (> 1)")
    p.add_argument("--seed", type=_count(0), default=0, help="random seed")
    p.set_defaults(func=_lazy("dgmrl_sumo.perf.env", "main_bench_env"))

    p = command("render", "write a GIF of one episode")
    p.add_argument("--scenario", default="left_turn", help=scenario_help)
    p.add_argument("--policy", default="expert", choices=drivers, help="a reference driver (ignored with --run)")
    p.add_argument("--run", default=None, metavar="DIR", help="a training run folder: drive its best checkpoint")
    p.add_argument("--out", default="episode.gif", metavar="GIF", help="the GIF to write")
    p.add_argument("--seed", type=_count(0), default=0, help="reset seed of the episode")
    p.add_argument("--split", default="test", choices=["train", "test"], help="which traffic seeds")
    p.add_argument("--max-steps", type=_count(1), default=None, help="step cap (default: the scenario's)")
    p.set_defaults(func=_lazy("dgmrl_sumo.report.render", "main_render"))
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserInputError as exc:
        print(str(exc).replace("\n", " "), file=sys.stderr)
        return EXIT_USER_ERROR
    except WorkerFailed as exc:
        print(str(exc).replace("\n", " "), file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
