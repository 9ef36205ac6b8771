"""The CLI's grammar: noun-then-verb commands, help on every option, exit code 2 for bad input."""

import argparse

import pytest

from ifo_bench.cli import build_parser, main


def _parsers(parser: argparse.ArgumentParser, path: str = "ifo-bench"):
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield from _parsers(child, f"{path} {name}")


def test_every_option_of_every_command_has_help_text():
    missing = [
        f"{path} {'/'.join(action.option_strings) or action.dest}"
        for path, parser in _parsers(build_parser())
        for action in parser._actions
        if not isinstance(action, (argparse._HelpAction, argparse._VersionAction, argparse._SubParsersAction))
        and not action.help
    ]
    assert not missing, f"options without --help text: {missing}"


def test_one_flag_name_per_concept():
    tasks_flags = {
        path: [a.option_strings for a in parser._actions if a.dest == "task" or a.dest == "tasks"]
        for path, parser in _parsers(build_parser())
    }
    for path, flags in tasks_flags.items():
        for options in flags:
            assert options[0] == "--tasks", f"{path} names its tasks option {options[0]}"
    boards = [a.option_strings[0] for _, p in _parsers(build_parser()) for a in p._actions if a.dest == "leaderboard"]
    assert boards and set(boards) == {"--leaderboard"}


def test_references_is_a_noun_with_verbs(capsys):
    assert main(["references", "show"]) == 0
    assert "Hopper" in capsys.readouterr().out
    with pytest.raises(SystemExit) as info:
        main(["references"])
    assert info.value.code == 2
    assert "show" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [
    ["evaluate", "gaifo", "--tasks", "nope"],
    ["references", "compute", "--tasks", "nope"],
    ["demos", "verify", "--tasks", "nope"],
    ["references", "draw"],
    ["submit"],
])
def test_bad_input_exits_with_code_2(argv, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert "error" in capsys.readouterr().err


@pytest.mark.parametrize("argv, dest, value", [
    (["evaluate", "random", "--output", "r.csv"], "output", "r.csv"),
    (["demos", "regenerate", "--task", "Hopper", "--output", "d"], "out", "d"),
    (["demos", "regenerate", "--task", "Hopper", "--out", "d"], "out", "d"),  # the older name still works
    (["demos", "export-minari", "--task", "Hopper", "--output", "m"], "path", "m"),
    (["demos", "export-minari", "--task", "Hopper", "--path", "m"], "path", "m"),
    (["leaderboard", "--file", "b.csv"], "leaderboard", "b.csv"),
    (["submit", "r.csv", "--file", "b.csv"], "leaderboard", "b.csv"),
    (["submit", "r.csv", "--leaderboard", "b.csv"], "leaderboard", "b.csv"),
])
def test_one_flag_name_per_concept_across_commands(argv, dest, value):
    """Where a command writes goes in --output; the record is --leaderboard (or --file) everywhere."""
    from ifo_bench.cli import build_parser

    assert getattr(build_parser().parse_args(argv), dest) == value
