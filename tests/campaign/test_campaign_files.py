"""Campaign files and the runner's header (issue 28, item 4): `set` and `overrides` take the dotted
keys `--set` takes, as paper.yaml's comment shows; the header names the torch threads the runs use."""
import re

import yaml

import dgmrl_sumo.campaign.runner as runner
from dgmrl_sumo.campaign.spec import CAMPAIGNS_DIR, load_campaign
from dgmrl_sumo.campaign.worker import is_trained, write_state
from dgmrl_sumo.cli import main
from dgmrl_sumo.training.validation import SelectConfig, Validator, read_evaluations


def campaign_file(tmp_path, **keys):
    data = {"storage": str(tmp_path / "runs"), "committed": str(tmp_path / "committed"), "steps": 100,
            "device": "cpu", "grid": [{"methods": ["dgmrl", "eprl"], "scenarios": ["left_turn"], "seeds": [0]}],
            **keys}
    path = tmp_path / "small.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_overrides_take_the_dotted_keys_of_paper_yamls_own_example(tmp_path):
    line = next(line for line in (CAMPAIGNS_DIR / "paper.yaml").read_text().splitlines()
                if line.startswith("overrides:"))
    example = yaml.safe_load(re.search(r"e\.g\. (\{.*\}\})", line).group(1))
    assert example == {"eprl": {"sac.lr": 1.0e-4}}
    campaign = load_campaign(campaign_file(tmp_path, overrides=example,
                                           set={"sac.gamma": 0.9, "sac": {"tau": 0.01}, "log.window": 5}))
    by_method = {run.method: run.config for run in campaign.runs}
    assert by_method["eprl"]["sac"]["lr"] == 1.0e-4 and by_method["dgmrl"]["sac"]["lr"] == 5.0e-5
    assert all(c["sac"]["gamma"] == 0.9 and c["sac"]["tau"] == 0.01 and c["log"]["window"] == 5
               for c in by_method.values())


def test_a_key_given_twice_or_unknown_in_dotted_form_is_one_line(tmp_path, capsys):
    twice = campaign_file(tmp_path, set={"sac.lr": 1.0e-4, "sac": {"lr": 2.0e-4}})
    assert main(["campaign", "run", str(twice)]) == 2
    assert "set: sac.lr is given twice" in capsys.readouterr().err
    unknown = campaign_file(tmp_path, overrides={"eprl": {"sac.lrr": 1.0}})
    assert main(["campaign", "run", str(unknown)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "overrides.eprl: unknown key 'sac.lrr'" in err, err
    assert not (tmp_path / "runs").exists()


def test_the_header_names_the_threads_a_file_sets(tmp_path, monkeypatch, capsys):
    threads = []
    monkeypatch.setattr(runner, "run_local", lambda jobs, parallel, report: [
        (threads.append(spec.torch_threads(offered)), report(spec, "not run")) for spec, offered in jobs])
    campaign = load_campaign(campaign_file(tmp_path, set={"torch_threads": 7}))  # more than the runner ever picks
    assert runner.run_campaign(campaign, parallel=1) == 1
    header = capsys.readouterr().out.splitlines()[0]
    assert "(torch_threads 7)" in header and threads == [7, 7], header


def test_a_run_that_spent_its_budget_short_of_the_steps_counts_as_trained_for_that_budget_only(tmp_path):
    write_state(tmp_path, trained_steps=49_700, finished_budget=50_000)  # a gate: no episode fitted in the last 300
    assert is_trained(tmp_path, 50_000) and not is_trained(tmp_path, 60_000)
    write_state(tmp_path, trained_steps=49_700, finished_budget=None)
    assert not is_trained(tmp_path, 50_000) and is_trained(tmp_path, 49_000)


def test_status_shows_the_validation_that_chose_each_runs_best_pt(tmp_path, capsys):
    campaign = load_campaign(campaign_file(tmp_path))
    dgmrl, eprl = campaign.runs
    validated = Validator({"scenario": "left_turn"}, ("bev",), SelectConfig(rule="validation"))
    validated.history = [{"step": s, "episodes": 100, "success_rate": rate, "collision_rate": 1 - rate,
                          "timeout_rate": 0.0, "mean_return": rate} for s, rate in ((0, 0.96), (100, 0.97), (200, 0.97))]
    dgmrl.run_dir.mkdir(parents=True)
    validated.write(dgmrl.run_dir / "evaluations.csv")
    assert read_evaluations(dgmrl.run_dir / "evaluations.csv") == validated.history
    assert main(["campaign", "status", str(campaign.path)]) == 0
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in capsys.readouterr().out.splitlines()
            if line.startswith("| left_turn/")}
    assert rows[dgmrl.name][4] == "0.97 (200)"  # a tie goes to the later evaluation, as best.pt does
    assert rows[eprl.name][4] == "-"  # no validation history
