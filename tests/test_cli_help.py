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


#: The switches of the command line: flags that take no value (anything else takes one).
SWITCHES = {"--debug", "--force", "--json", "--quiet", "--nominal", "--corners", "--grid", "--table", "--report"}

#: Named like a switch, takes a value (its help says so).
TAKES_A_VALUE = {("hsv l1-check", "--grid")}  # a trim-map file; hsv margins --grid is the switch


def _options(name, parser):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub, p in a.choices.items():
                yield from _options(f"{name} {sub}", p)
        elif a.option_strings and not isinstance(a, argparse._HelpAction) and a.dest != "version":
            yield name, a


def test_switches_take_no_value_and_are_off_unless_given():
    """--force, --json, --no-plots, --allow-long, ... are switches on every command that has them: ``hsv bench
    --no-process`` must not swallow the next argument as its value.  Each is off by default (l1-check's --corners,
    None, means "the command's own default")."""
    found = 0
    for command, a in _options("hsv", build_parser()):
        flag = a.option_strings[-1]
        switch = (flag in SWITCHES or flag.startswith(("--no-", "--allow-"))) and (command, flag) not in TAKES_A_VALUE
        assert (a.nargs == 0) == switch, f"{command} {flag}: nargs {a.nargs!r}"
        if switch:
            found += 1
            assert isinstance(a, argparse._StoreTrueAction), f"{command} {flag}"
            assert a.default is (None if (command, flag) == ("hsv l1-check", "--corners") else False), \
                f"{command} {flag}"
    assert found >= 30  # the walk reaches every command (37 switches when written)
