"""Run the test suite on float kernels this CPU does not pick by itself.

The suite must pass on any x86-64 CPU (issue 24), but a session only gets the machine it
gets. The float results that differ between CPU kinds come from the kernels the numeric
libraries choose at run time from the CPU's instruction sets, and each library lets them be
forced by an environment variable (:data:`FOREIGN_KERNELS`): MKL's (torch's matrix
products), ATen's vectorized loops, OpenBLAS's (numpy's matrix products) and numpy's own
SIMD loops. Under them the frozen experts round differently from this CPU's default, as
another CPU kind's would (checked first; the run stops if they do not), so a test whose
expected numbers hold only on the rounding of the machine they were written on fails here.

It is evidence, not a proof: it cannot produce the AVX-512 kernels of a CPU that has them
(MKL and ATen refuse instruction sets the CPU lacks), only other kernels than the default.

Usage:
    python scripts/foreign_kernels.py            # the README's test command (python -m pytest)
    python scripts/foreign_kernels.py tests/test_demos.py -x   # pytest's arguments
    python scripts/foreign_kernels.py --check    # only show that the rounding changes

Exit status: pytest's; 10 when the variables change no rounding on this machine (the suite
is then not run).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: Environment that makes each numeric library use kernels it would not choose on an
#: AVX2 / AVX-512 machine: MKL's conditional-numerical-reproducibility "compatible" code
#: path, ATen's scalar (non-vectorized) kernels, OpenBLAS's Sandy Bridge kernels (AVX
#: without FMA) and numpy's baseline loops (no AVX2/FMA3 dispatch).
FOREIGN_KERNELS: dict[str, str] = {
    "MKL_CBWR": "COMPATIBLE",
    "ATEN_CPU_CAPABILITY": "default",
    "OPENBLAS_CORETYPE": "Sandybridge",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3",
}

#: Set by some machines themselves, where older OpenBLAS builds compute wrong results or crash
#: on their processor: kept as the machine has it, never overridden.
_MACHINE_SET = ("OPENBLAS_CORETYPE",)

#: The exit status when the variables change no rounding here (none of pytest's own, 0-5).
NOT_FOREIGN = 10


#: Run in a child: the sha256 of the frozen experts' float32 actions on the first 200 shipped
#: observations of every task, the quantity whose last bits differ between CPU kinds.
_EXPERT_DIGEST = """
import hashlib, numpy as np
from ifo_bench.demos import TASKS, verify_task
from ifo_bench.envs.registration import get_env_id
from ifo_bench.experts import load_expert
digest = hashlib.sha256()
for task in TASKS:
    expert = load_expert(get_env_id(task))
    for obs in verify_task(task)["observations"][:200]:
        digest.update(np.asarray(expert(obs), dtype=np.float32).tobytes())
print(digest.hexdigest())
"""


def own_environment() -> dict[str, str]:
    """This process's environment as it is: the kernels this CPU (or its machine's setup) picks."""
    return dict(os.environ)


def foreign_environment() -> dict[str, str]:
    """This process's environment with :data:`FOREIGN_KERNELS` set (a variable the machine
    itself sets for OpenBLAS's sake is left as it is)."""
    environment = {**os.environ, **FOREIGN_KERNELS}
    for key in _MACHINE_SET:
        if key in os.environ:
            environment[key] = os.environ[key]
    return environment


def expert_digest(environment: dict[str, str]) -> str:
    """The frozen experts' actions' digest computed in a child process with ``environment``."""
    result = subprocess.run([sys.executable, "-c", _EXPERT_DIGEST], env=environment, cwd=ROOT,
                            capture_output=True, text=True, check=False)
    if result.returncode != 0:
        raise RuntimeError(f"computing the experts' actions failed:\n{result.stderr.strip()}")
    return result.stdout.strip()


def rounding_changes() -> tuple[str, str]:
    """The experts' digest on this CPU's own kernels and on the foreign ones."""
    return expert_digest(own_environment()), expert_digest(foreign_environment())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only show that the experts' rounding changes")
    args, pytest_args = parser.parse_known_args(argv)
    own, foreign = rounding_changes()
    foreign_env = foreign_environment()
    settings = " ".join(f"{key}={foreign_env[key]}" for key in FOREIGN_KERNELS)
    print(f"experts' actions on this CPU's kernels: {own[:16]}; under {settings}: {foreign[:16]}")
    if own == foreign:
        print("the variables no longer change the experts' rounding (a library ignores them now?): "
              "find another lever before trusting a pass here", file=sys.stderr)
        return NOT_FOREIGN
    if args.check:
        return 0
    return subprocess.run([sys.executable, "-m", "pytest", *pytest_args], env=foreign_env,
                          cwd=ROOT, check=False).returncode


if __name__ == "__main__":
    sys.exit(main())
