"""`train`: from command-line arguments to a resolved config, a run folder and the family's trainer.

The run folder is locked (core.runlock) for the whole training, resumed or fresh: a second `train`
on a folder another process trains in is refused before it changes anything there."""
from __future__ import annotations

from pathlib import Path

import yaml

from dgmrl_sumo.agents.factory import family_of
from dgmrl_sumo.core.config import load_config, parse_set
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import check_writable
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.core.runlock import hold_run_folder, refuse_if_held
from dgmrl_sumo.envs.spec import decision_kwargs_of
from dgmrl_sumo.scenarios.catalogue import get_scenario
from dgmrl_sumo.training.base import WINDOW_SUCCESS_RATE, BaseTrainer, default_run_dir
from dgmrl_sumo.training.gate import GateTrainer
from dgmrl_sumo.training.off_policy import SACKLTrainer
from dgmrl_sumo.training.on_policy import PPOTrainer
from dgmrl_sumo.training.prior_pipeline import check_prior_settings
from dgmrl_sumo.training.validation import SelectConfig

#: the trainer of each family of agents.factory.FAMILIES (tests/project/test_method_registry.py: the same families)
TRAINERS: dict[str, type[BaseTrainer] | type[GateTrainer]] = {"sac_kl": SACKLTrainer, "ppo": PPOTrainer,
                                                              "gate": GateTrainer}


def config_from_args(args) -> tuple[dict, Path]:
    """The resolved config and run folder of `train` arguments (a resumed run keeps its config)."""
    overrides = parse_set(args.set or [])
    for key in ("scenario", "seed", "device"):
        value = getattr(args, key, None)
        if value is not None:
            overrides[key] = value
    if args.steps is not None:
        overrides["total_steps"] = args.steps
    if args.resume:
        if not args.out:
            config = load_config(args.algo, overrides)
            run_dir = default_run_dir(config)
        else:
            run_dir = Path(args.out)
        refuse_if_held(run_dir)
        saved = run_dir / "config.yaml"
        if not saved.is_file():
            raise UserInputError(f"{display(saved)}: no run to resume (train it first, without RESUME)")
        config = yaml.safe_load(saved.read_text())
        if args.steps is not None:
            config["total_steps"] = args.steps
        return config, run_dir
    config = load_config(args.algo, overrides, getattr(args, "config", None))
    get_scenario(config["scenario"])
    for key in ("n_envs", "total_steps"):
        if config[key] < 1:
            raise UserInputError(f"{key}: must be >= 1, got {config[key]!r}")
    # the agent's, the prior's, the checkpoint choice's and the decision interval's settings,
    # before the run folder exists
    family = family_of(config)
    family.settings_of(config)
    SelectConfig.from_dict(config.get("select"))
    decision_kwargs_of(config)
    if family.uses_prior(config):
        check_prior_settings(config)
    run_dir = Path(args.out) if args.out else default_run_dir(config)
    refuse_if_held(run_dir)
    refuse_finished_run(run_dir)
    return config, run_dir


def refuse_finished_run(run_dir: Path) -> None:
    """A fresh start must not overwrite a run that has a checkpoint."""
    if (run_dir / "checkpoints" / "last.pt").exists():
        raise UserInputError(f"{display(run_dir)}: already holds a run (pass --resume / RESUME=1, or another --out)")


def make_trainer(config: dict, run_dir: Path, resume: bool = False,
                 progress: bool = True) -> BaseTrainer | GateTrainer:
    """The trainer of a config's family (TRAINERS)."""
    family_of(config)  # an unknown family is a user error, not a KeyError
    return TRAINERS[config["family"]](config, run_dir, resume=resume, progress=progress)


def main_train(args) -> int:
    if args.out:
        refuse_if_held(args.out)  # before the write check, which touches the folder
        check_writable(args.out, "--out", folder=True)
    config, run_dir = config_from_args(args)
    command = (f"train --algo {config.get('method')} --scenario {config.get('scenario')} --seed {config.get('seed')} "
               f"--out {display(run_dir)}" + (" --resume" if args.resume else ""))
    with hold_run_folder(run_dir, command):
        if not args.resume:  # again, locked: another fresh `train` may have got there since the check
            refuse_finished_run(run_dir)
        result = make_trainer(config, run_dir, resume=args.resume, progress=not args.quiet).run()
    print(f"run saved in {display(run_dir)}: {result['steps']} steps, {result['episodes']} episodes, "
          f"success rate (last {config['log']['window']}) {result[WINDOW_SUCCESS_RATE]:.2f}")
    return 0
