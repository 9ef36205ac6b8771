"""scripts/mutation_check.py's planted bugs stay plantable: each mutant's snippet occurs once
in its file, so a refactor that moves the code fails here and updates the mutant, instead of
the check reporting it "stale" the next time someone runs it (three were, 18 Dec 2026)."""

from pathlib import Path

import pytest

from scripts_loader import load_script

ROOT = Path(__file__).resolve().parents[1]




mutation_check = load_script("mutation_check")


@pytest.mark.parametrize("number, mutant", list(enumerate(mutation_check.MUTANTS, 1)),
                         ids=[f"{k}-{m.path}" for k, m in enumerate(mutation_check.MUTANTS, 1)])
def test_each_mutants_snippet_occurs_once_in_its_file(number, mutant):
    count = (ROOT / mutant.path).read_text().count(mutant.original)
    assert count == 1, (f"mutant {number} ({mutant.bug}): its snippet occurs {count} times in {mutant.path}; "
                        "update it in scripts/mutation_check.py to the code as it is now")
    assert mutant.mutated != mutant.original


def test_every_mutant_has_module_tests_that_exist():
    for mutant in mutation_check.MUTANTS:
        tests = mutation_check.relevant_tests(mutant.path)
        assert tests and all((ROOT / test).is_file() for test in tests), mutant
