"""The mutation list of tests/mutants.py (issue 39, item 6) applies to the current sources: every substitution's
`old` text occurs exactly once where the mutant applies it, so that a change of the laws, the tasks or the
presets cannot leave a mutant silently testing nothing; and every test the run selects is labelled."""

import pytest

from tests import mutants


def test_every_mutant_applies_exactly_once_to_the_current_sources():
    assert len(mutants.MUTANTS) >= 20
    assert len({m.name for m in mutants.MUTANTS}) == len(mutants.MUTANTS)
    for m in mutants.MUTANTS:
        texts = mutants.mutated(m)  # ValueError unless each old occurs exactly once
        for file, text in texts.items():
            assert text != (mutants.ROOT / file).read_text(), m.name  # it changes something


def test_a_substitution_that_does_not_apply_is_refused():
    ghost = mutants.Mutant("ghost", "a text that is nowhere", ((mutants.K, "no such text in the laws", "x"),))
    with pytest.raises(ValueError, match="ghost.*occurs 0 times"):
        mutants.mutated(ghost)
    twice = mutants.Mutant("twice", "a text that occurs more than once", ((mutants.K, "return tau", "x"),))
    with pytest.raises(ValueError, match="twice.*not once"):
        mutants.mutated(twice)


def test_every_selected_test_file_exists_and_has_a_kind():
    for test in (*mutants.PROPERTY_TESTS, *mutants.COPY_TESTS):
        assert (mutants.ROOT / test.split("::")[0]).exists(), test
        assert mutants.kind_of(test) in ("paper", "source", "generic", "restated", "copy"), test
    assert mutants.kind_of("tests/test_kernels.py::test_each_law_4_to_8_equals_its_numpy_form[4]") == "copy"
    assert mutants.kind_of("tests/test_controllers.py::test_contract_finite_shape_deterministic[1]") == "generic"
    for test in mutants.RESTATED:  # left out of stage 1, and a real test's id
        assert mutants.kind_of(test) == "restated" and test not in mutants.PROPERTY_TESTS
        file, name = test.split("::")
        assert f"def {name}(" in (mutants.ROOT / file).read_text(), test
