"""A learned driver from a run folder: a checkpoint whose networks do not fit its config is one line."""
import shutil

import pytest
import torch
from helpers.runs import COMMITTED

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.run_files import checkpoint_of_run
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.drivers.learned import load_policy


def test_checkpoint_with_weights_that_do_not_fit_is_one_line(tmp_path):
    ck = load_checkpoint(checkpoint_of_run(COMMITTED))
    nets = ck["agent"]["nets"]
    name = next(k for k, v in nets.items() if v.dim() == 2)
    nets[name] = nets[name][:, :3].clone()
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(COMMITTED / "prior.pt", run / "prior.pt")
    torch.save(ck, run / "checkpoints" / "last.pt")
    with pytest.raises(UserInputError, match="last.pt: its networks do not match its config"):
        load_policy(run=run)
