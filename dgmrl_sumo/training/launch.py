"""`train`: from command-line arguments to a resolved config, a run folder and the family's trainer."""
from __future__ import annotations

from pathlib import Path

import yaml

from dgmrl_sumo.agents.ppo import PPOConfig
from dgmrl_sumo.agents.sac_kl import SACKLConfig
from dgmrl_sumo.core.config import load_config, parse_set
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import check_writable
from dgmrl_sumo.core.paths import display
from dgmrl_sumo.scenarios.catalogue import get_scenario
from dgmrl_sumo.training.artifacts import check_prior_settings
from dgmrl_sumo.training.base import BaseTrainer, default_run_dir
from dgmrl_sumo.training.off_policy import Trainer
from dgmrl_sumo.training.on_policy import PPOTrainer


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
    # the agent's and the prior's settings, before the run folder exists
    if config["family"] == "sac_kl":
        SACKLConfig.from_dict(config["sac"], seed=int(config["seed"]))
        if config["sac"]["use_prior"]:
            check_prior_settings(config)
    else:
        PPOConfig.from_dict(config["ppo"], seed=int(config["seed"]))
    run_dir = Path(args.out) if args.out else default_run_dir(config)
    if (run_dir / "checkpoints" / "last.pt").exists():
        raise UserInputError(f"{display(run_dir)}: already holds a run (pass --resume / RESUME=1, or another --out)")
    return config, run_dir


def make_trainer(config: dict, run_dir: Path, resume: bool = False, progress: bool = True) -> BaseTrainer:
    """The trainer of a config's family: Trainer (sac_kl) or PPOTrainer (ppo, gail)."""
    if config["family"] == "ppo":
        return PPOTrainer(config, run_dir, resume=resume, progress=progress)
    return Trainer(config, run_dir, resume=resume, progress=progress)


def main_train(args) -> int:
    if args.out:
        check_writable(args.out, "--out", folder=True)
    config, run_dir = config_from_args(args)
    result = make_trainer(config, run_dir, resume=args.resume, progress=not args.quiet).run()
    print(f"run saved in {display(run_dir)}: {result['steps']} steps, {result['episodes']} episodes, "
          f"success rate (last {config['log']['window']}) {result['success_rate_20']:.2f}")
    return 0
