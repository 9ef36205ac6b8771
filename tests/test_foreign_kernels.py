"""scripts/foreign_kernels.py: the suite on other float kernels than this CPU's, and its refusal
to vouch for a run whose variables no longer change the experts' rounding."""

from pathlib import Path

from scripts_loader import load_script

ROOT = Path(__file__).resolve().parents[1]




foreign_kernels = load_script("foreign_kernels")


def test_the_foreign_environment_forces_every_librarys_kernels(monkeypatch):
    for key in foreign_kernels.FOREIGN_KERNELS:
        monkeypatch.delenv(key, raising=False)
    monkeypatch.setenv("SOMETHING_ELSE", "kept")
    environment = foreign_kernels.foreign_environment()
    assert {key: environment[key] for key in foreign_kernels.FOREIGN_KERNELS} == foreign_kernels.FOREIGN_KERNELS
    assert environment["SOMETHING_ELSE"] == "kept"
    assert foreign_kernels.own_environment()["SOMETHING_ELSE"] == "kept"
    assert "MKL_CBWR" not in foreign_kernels.own_environment()


def test_an_openblas_core_type_the_machine_sets_is_kept(monkeypatch):
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")  # as a machine sets it where older builds crash
    environment = foreign_kernels.foreign_environment()
    assert environment["OPENBLAS_CORETYPE"] == "Haswell"
    assert environment["MKL_CBWR"] == "COMPATIBLE"


def test_variables_that_change_no_rounding_stop_the_run(monkeypatch, capsys):
    monkeypatch.setattr(foreign_kernels, "rounding_changes", lambda: ("same", "same"))
    ran = []
    monkeypatch.setattr(foreign_kernels.subprocess, "run", lambda *args, **kwargs: ran.append(args))
    assert foreign_kernels.main(["tests/test_demos.py"]) == foreign_kernels.NOT_FOREIGN == 10
    assert not ran, "the suite must not run when the foreign kernels are not foreign"
    assert "no longer change the experts' rounding" in capsys.readouterr().err


def test_the_suite_runs_under_the_foreign_environment(monkeypatch):
    monkeypatch.setattr(foreign_kernels, "rounding_changes", lambda: ("own", "foreign"))
    calls = []

    class Finished:
        returncode = 0

    def run(command, **kwargs):
        calls.append((command, kwargs["env"]))
        return Finished()

    monkeypatch.setattr(foreign_kernels.subprocess, "run", run)
    assert foreign_kernels.main(["tests/test_demos.py", "-x"]) == 0
    (command, environment), = calls
    assert command[1:] == ["-m", "pytest", "tests/test_demos.py", "-x"]
    assert environment["ATEN_CPU_CAPABILITY"] == "default"
