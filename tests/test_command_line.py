"""Numbers a user types on the command line: every option of every command that takes a number
or comma-separated numbers accepts a leading minus sign (argparse alone reads ``-2.21,...`` as
an unknown option), and a bad value is still one line with exit status 2."""

from __future__ import annotations

import json

import numpy as np
import pytest

from harness.cli import fig1, iso_cube, regression, report
from harness.cli.campaign import run_campaign_main
from harness.cli.command_line import ArgumentParser, parse_numbers
from harness.cli.polytope import main as polytope_main
from harness.cli.polytope import parse_request
from harness.errors import CommandLineError

# The paper's Fig. 1 second configuration: every joint but the last two negative.
Q2 = "-2.21,-1.64,-0.35,-1.81,-1.64,1.67,0.95"


def _parser() -> ArgumentParser:
    parser = ArgumentParser(prog="demo")
    parser.add_numbers_argument("--q")
    parser.add_numbers_argument("--margin", type=float, default=0.0)
    parser.add_argument("--name")
    parser.add_argument("rest", nargs="*")
    return parser


@pytest.mark.parametrize(
    ("argv", "q", "margin", "name", "rest"),
    [
        (["--q", "-2.21,-1.64"], "-2.21,-1.64", 0.0, None, []),
        (["--q=-2.21,-1.64"], "-2.21,-1.64", 0.0, None, []),
        (["--q", "-.5,1"], "-.5,1", 0.0, None, []),
        (["--q", "1,-2"], "1,-2", 0.0, None, []),
        (["--margin", "-1e-3"], None, -1e-3, None, []),  # argparse alone: "expected one argument"
        (["--mar", "-1e-3"], None, -1e-3, None, []),  # an abbreviation argparse would expand
        (["--q", "-inf,1"], "-inf,1", 0.0, None, []),  # joined, then refused by parse_numbers
        (["--name", "x", "--", "--q", "-1,2"], None, 0.0, "x", ["--q", "-1,2"]),  # after --: untouched
    ],
)
def test_negative_values_reach_their_number_options(argv, q, margin, name, rest):
    """A value starting with a minus sign and a digit, a point, inf or nan goes to the number
    option before it, written out or abbreviated; nothing after ``--`` is touched."""
    args = _parser().parse_args(argv)
    assert (args.q, args.margin, args.name, args.rest) == (q, margin, name, rest)


def test_other_options_keep_argparses_reading(capsys):
    """An option that takes no numbers is not given a following negative value: argparse's own
    one-line error, exit 2, as for any missing value."""
    with pytest.raises(SystemExit) as info:
        _parser().parse_args(["--name", "-2,3"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err == "demo: error: argument --name: expected one argument\n"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("1,,2", "--q: not a comma-separated list of numbers: '1,,2'"),
        ("1,a", "--q: not a comma-separated list of numbers: '1,a'"),
        ("-inf,1", "--q: values must be finite, got '-inf,1'"),
        ("nan", "--q: values must be finite, got 'nan'"),
    ],
)
def test_bad_numbers_are_refused_naming_the_option(text, message):
    """parse_numbers refuses an empty item, a word, an infinity, a NaN, naming the option."""
    with pytest.raises(CommandLineError) as info:
        parse_numbers(text, "--q")
    assert str(info.value) == message
    np.testing.assert_array_equal(parse_numbers("-2.21, 1e-3 ,-0", "--q"), [-2.21, 1e-3, -0.0])


def test_deviation_polytope_takes_the_papers_negative_configuration():
    """``--q -2.21,...`` (Fig. 1's second configuration) is read as the configuration."""
    request, _ = parse_request(["--controller", "joint_ct", "--q", Q2, "--force-box", "1,1,1"])
    np.testing.assert_array_equal(request.q, [float(v) for v in Q2.split(",")])


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--kp", "-500,500,500", "--kp: gains must be > 0, got '-500,500,500'"),
        ("--force-box", "-1,1,1", "--force-box: half-widths must be > 0 [N]"),
        ("--torque-box", "-1,1,1", "--torque-box: half-widths must be > 0 [N·m]"),
        ("--max-deviation", "-0.001,0.001,0.001", "--max-deviation: half-widths must be > 0 [m]"),
        ("--tolerance", "-0.001,0.001,0.001", "--tolerance: half-widths must be > 0 [m]"),
        ("--margin", "-1e-3", "--margin: must be >= 0, got -0.001"),
        ("--min-gain", "-1e-3", "--min-gain: must be >= 0, got -0.001"),
    ],
)
def test_each_number_option_of_deviation_polytope_reads_a_negative_value(capsys, option, value, message):
    """Every number option of deviation-polytope receives a value with a leading minus sign
    (so that its own check, not argparse, answers): one line naming the option, exit 2."""
    args = ["--controller", "cartesian_ct", "--q", Q2, "--force-box", "1,1,1", option, value]
    assert polytope_main(args) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and message in err, err


def test_deviation_polytope_runs_at_the_negative_configuration(capsys):
    """The whole command at Fig. 1's second configuration: exit 0, its polytope printed."""
    assert polytope_main(["--controller", "joint_ct", "--q", Q2, "--force-box", "1,1,1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["volume"] > 0


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--margin", "-0.1"], "iso-cube: error: --margin: must be a number >= 0 [rad], got -0.1"),
        (["--margin", "-1e-3"], "iso-cube: error: --margin: must be a number >= 0 [rad], got -0.001"),
        (["--floor", "nan"], "iso-cube: error: --floor: must be a finite height [m], got nan"),
        (["--floor", "x"], "iso-cube: error: argument --floor: invalid float value: 'x'"),
    ],
)
def test_iso_cube_numbers_are_checked_in_one_line(capsys, argv, message):
    """iso-cube's --margin and --floor read negative values (a negative margin is refused,
    naming it) and refuse what is not a finite number, in one line, exit 2."""
    with pytest.raises(SystemExit) as info:
        iso_cube.main(argv)
    assert info.value.code == 2
    assert capsys.readouterr().err == message + "\n"


def test_iso_cube_floor_takes_a_negative_height():
    """``--floor -0.05`` (below the base) is a height, not an option."""
    args = iso_cube.argument_parser().parse_args(["--floor", "-5e-2", "--margin", "0.2"])
    assert (args.floor, args.margin) == (-0.05, 0.2)


@pytest.mark.parametrize(
    ("command", "argv", "prog"),
    [
        (run_campaign_main, ["--workers", "x"], "run-campaign"),
        (run_campaign_main, ["--workers", "0"], "run-campaign"),
        (run_campaign_main, ["--shard-configs", "-1"], "run-campaign"),
        (report.main, [], "campaign-report"),
        (regression.main, ["--bogus"], "check-regression"),
        (fig1.main, ["--out"], "paper-fig1"),
    ],
)
def test_every_commands_usage_errors_are_one_line(capsys, command, argv, prog):
    """The other commands' usage errors (a bad integer, a negative shard size, a missing
    argument, an unknown option) are one line too, exit 2."""
    with pytest.raises(SystemExit) as info:
        command(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{prog}: error: ") and err.count("\n") == 1, err
