"""Every command and every flag says what it is for in ``--help`` (python-control's docstring meta-test, for
the command line): a parser or flag added without help would show a bare name."""
import argparse

import pytest

from hsv_casadi.cli.main import build_parser


def _subparsers(parser):
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action, action.choices


def test_every_command_has_a_description_in_the_command_list():
    action, choices = _subparsers(build_parser())
    described = {a.dest: a.help for a in action._choices_actions}
    assert set(described) == set(choices)
    for name, text in described.items():
        assert text and len(text.split()) >= 3, name


@pytest.mark.parametrize("command", sorted(_subparsers(build_parser())[1]))
def test_every_flag_of_every_command_has_help(command):
    parser = _subparsers(build_parser())[1][command]
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, text in ((c.dest, c.help) for c in a._choices_actions):
                assert text, f"hsv {command} {sub}"
            continue
        assert a.help, f"hsv {command} {'/'.join(a.option_strings) or a.dest} has no help"
