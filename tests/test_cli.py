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
    from ifo_bench.cli import _OldSpelling

    names = {"task": "--tasks", "tasks": "--tasks", "leaderboard": "--leaderboard", "demos": "--demos",
             "out": "--output", "path": "--output", "output": "--output"}
    seen = set()
    for path, parser in _parsers(build_parser()):
        for action in parser._actions:
            if action.dest not in names:
                continue
            if isinstance(action, _OldSpelling):  # an old spelling: hidden, pointing at the one name
                assert action.help == argparse.SUPPRESS and action.new == names[action.dest], (path, action)
            else:
                assert action.option_strings == [names[action.dest]], f"{path} spells it {action.option_strings}"
                seen.add(names[action.dest])
    assert seen == {"--tasks", "--leaderboard", "--demos", "--output"}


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
    (["demos", "regenerate", "--tasks", "Hopper", "--output", "d"], "out", "d"),
    (["demos", "regenerate", "--tasks", "Hopper", "--demos", "3"], "demos", 3),
    (["demos", "export-minari", "--tasks", "Hopper", "--output", "m"], "path", "m"),
    (["demos", "export-minari", "--tasks", "Hopper", "--demos", "3"], "demos", 3),
    (["evaluate", "random", "--demos", "1", "5"], "demos", [1, 5]),
    (["submit", "r.csv", "--leaderboard", "b.csv"], "leaderboard", "b.csv"),
    (["leaderboard", "--leaderboard", "b.csv"], "leaderboard", "b.csv"),
])
def test_one_flag_name_per_concept_across_commands(argv, dest, value, capsys):
    """Where a command writes goes in --output; the record is --leaderboard, demo counts --demos and
    tasks --tasks everywhere."""
    from ifo_bench.cli import build_parser

    assert getattr(build_parser().parse_args(argv), dest) == value
    assert "deprecated" not in capsys.readouterr().err


@pytest.mark.parametrize("argv, old, new, dest, value", [
    (["demos", "regenerate", "--task", "Hopper"], "--task", "--tasks", "task", ["Hopper"]),
    (["demos", "regenerate", "--tasks", "Hopper", "--out", "d"], "--out", "--output", "out", "d"),
    (["demos", "regenerate", "--tasks", "Hopper", "--episodes", "3"], "--episodes", "--demos", "demos", 3),
    (["demos", "export-minari", "--task", "Hopper", "--path", "m"], "--path", "--output", "path", "m"),
    (["evaluate", "random", "--task", "hopper"], "--task", "--tasks", "tasks", ["Hopper"]),
    (["leaderboard", "--file", "b.csv"], "--file", "--leaderboard", "leaderboard", "b.csv"),
    (["submit", "r.csv", "--file", "b.csv"], "--file", "--leaderboard", "leaderboard", "b.csv"),
])
def test_an_old_spelling_still_works_says_so_and_is_not_in_the_help(argv, old, new, dest, value, capsys):
    from ifo_bench.cli import build_parser, main

    assert getattr(build_parser().parse_args(argv), dest) == value
    assert f"{old} is deprecated and goes in the next release; write {new}" in " ".join(capsys.readouterr().err.split())
    command = argv[:2] if argv[0] == "demos" else argv[:1]
    with pytest.raises(SystemExit):
        main([*command, "--help"])
    shown = capsys.readouterr().out
    assert new in shown and f"{old} " not in shown and f"{old}," not in shown


def test_a_required_option_given_in_its_old_spelling_counts_and_missing_is_an_error(capsys):
    from ifo_bench.cli import main

    with pytest.raises(SystemExit) as info:
        main(["demos", "export-minari", "--demos", "1"])
    assert info.value.code == 2 and "the following arguments are required: --tasks" in capsys.readouterr().err
