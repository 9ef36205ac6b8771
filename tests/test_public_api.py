"""The public API: what ``ifo_bench`` exports, keyword-only options, deprecated names."""

import inspect
import warnings

import pytest

import ifo_bench


def test_the_package_exports_what_the_readme_uses():
    for name in ["Agent", "TrainContext", "Trajectory", "get_env_id", "load_demos", "load_expert", "make",
                 "normalized_score", "reference_returns", "register_envs", "ENV_IDS", "TASKS"]:
        assert name in ifo_bench.__all__ and getattr(ifo_bench, name) is not None


def test_get_env_id_names_both_variants():
    assert ifo_bench.get_env_id("Hopper") == "IfO/Hopper-v0"
    assert ifo_bench.get_env_id("Hopper", "pixels") == "IfO/Hopper-pixels-v0"


def test_the_old_env_id_helper_still_works_and_warns_but_is_not_exported():
    with pytest.warns(DeprecationWarning, match="goes in the next release; use ifo_bench.get_env_id"):
        assert ifo_bench.env_id("Walker2D", "pixels") == "IfO/Walker2D-pixels-v0"
    assert "env_id" not in ifo_bench.__all__


def test_a_count_of_demos_is_n_demos_everywhere_and_the_old_n_still_works_and_warns():
    import inspect

    from ifo_bench.demo_recording import record_demos, regenerate, write_demos
    from ifo_bench.minari_export import export_minari

    for function in (ifo_bench.load_demos, record_demos, write_demos, regenerate, export_minari):
        assert "n_demos" in inspect.signature(function).parameters, function.__name__
    with pytest.warns(DeprecationWarning, match="load_demos.n=. is deprecated and goes in the next release"):
        (old,) = ifo_bench.load_demos("IfO/InvertedDoublePendulum-v0", n=1)
    (new,) = ifo_bench.load_demos("IfO/InvertedDoublePendulum-v0", n_demos=1)
    assert (old.observations == new.observations).all()
    with pytest.raises(TypeError, match="give one"):
        ifo_bench.load_demos("IfO/InvertedDoublePendulum-v0", n_demos=1, n=1)


def test_names_say_what_they_hold():
    """The normalized score has a home of its own, and the protocol class does not shadow typing.Protocol."""
    import ifo_bench.protocol
    import ifo_bench.scoring

    assert ifo_bench.normalized_score is ifo_bench.scoring.normalized_score
    assert not hasattr(ifo_bench.protocol, "Protocol")
    assert type(ifo_bench.protocol.get_protocol("quick")).__name__ == "EvaluationProtocol"


def test_the_package_itself_uses_no_deprecated_name():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        from ifo_bench.protocol import PROTOCOLS

        assert PROTOCOLS["quick"].env_ids[0] == "IfO/InvertedPendulumSwingup-v0"


@pytest.mark.parametrize("function, keyword_only", [
    ("ifo_bench.load_demos", {"with_actions", "directory", "n"}),
    ("ifo_bench.rollout.run_episode", {"record"}),
    ("ifo_bench.evaluate.sweep", {"workers", "backend", "address", "on_row", "time_limit_s", "on_progress",
                                  "snapshot_every_s", "sandboxed", "agent_info"}),
    ("ifo_bench.evaluate.run_one", {"snapshot", "snapshot_every_s", "on_progress", "sandboxed"}),
    ("ifo_bench.results.read_results", {"strict"}),
    ("ifo_bench.experts.load_expert", {"verify"}),
])
def test_optional_parameters_are_keyword_only(function, keyword_only):
    import importlib

    module, _, name = function.rpartition(".")
    signature = inspect.signature(getattr(importlib.import_module(module), name))
    kinds = {p.name: p.kind for p in signature.parameters.values()}
    assert {n for n, k in kinds.items() if k is inspect.Parameter.KEYWORD_ONLY} == keyword_only


def test_with_actions_cannot_be_passed_by_position():
    with pytest.raises(TypeError):
        ifo_bench.load_demos("IfO/InvertedPendulumSwingup-v0", 1, True)


@pytest.mark.parametrize("function", [
    ifo_bench.get_env_id, ifo_bench.load_demos, ifo_bench.normalized_score, ifo_bench.reference_returns,
    ifo_bench.make,
])
def test_public_functions_are_typed_and_document_their_arguments(function):
    signature = inspect.signature(function)
    for parameter in signature.parameters.values():
        assert parameter.annotation is not inspect.Parameter.empty, f"{function.__name__}({parameter.name}) has no type"
    assert signature.return_annotation is not inspect.Signature.empty
    assert "Args:" in function.__doc__ and "Returns:" in function.__doc__


PUBLIC_MODULES = ["ifo_bench.agent", "ifo_bench.aggregate", "ifo_bench.curves", "ifo_bench.demos", "ifo_bench.evaluate",
                  "ifo_bench.experts", "ifo_bench.fileio", "ifo_bench.leaderboard", "ifo_bench.leaderboard_html",
                  "ifo_bench.minari_export", "ifo_bench.protocol", "ifo_bench.references", "ifo_bench.results",
                  "ifo_bench.rollout", "ifo_bench.envs.registration"]


def test_every_public_function_has_a_docstring_and_type_hints():
    import importlib

    lacking = []
    for name in PUBLIC_MODULES:
        module = importlib.import_module(name)
        for attr, function in vars(module).items():
            if attr.startswith("_") or not inspect.isfunction(function) or function.__module__ != name:
                continue
            signature = inspect.signature(function)
            untyped = [p for p, v in signature.parameters.items() if v.annotation is inspect.Parameter.empty]
            if untyped or signature.return_annotation is inspect.Signature.empty or not function.__doc__:
                lacking.append(f"{name}.{attr}")
    assert not lacking, f"public functions without a docstring or full type hints: {lacking}"
