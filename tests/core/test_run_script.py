"""run_script: how the experiments scripts report bad input (one line, exit code 2)."""
import pytest

from dgmrl_sumo.core.errors import UserInputError, run_script


def test_a_scripts_user_error_is_one_line_naming_the_script_and_exit_code_2(capsys):
    def main():
        raise UserInputError("--prior nowhere.pt: no such file")

    with pytest.raises(SystemExit) as exit_info:
        run_script(main, "/somewhere/experiments/scripts/gate_prior.py")
    assert exit_info.value.code == 2
    assert capsys.readouterr().err == "gate_prior.py: --prior nowhere.pt: no such file\n"


def test_other_errors_are_not_taken_for_user_errors():
    def main():
        raise ValueError("a bug")

    with pytest.raises(ValueError, match="a bug"):
        run_script(main, "gate_prior.py")
