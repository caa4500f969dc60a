"""The threads settings: ``auto``, the errors that name the field, and OpenMP's wait policy."""

import os
import subprocess
import sys

import pytest
import torch

from oversight_rl.physics.threads import (
    resolve_threads,
    threads_argument,
    usable_cores,
    use_threads,
)


def test_auto_is_every_usable_core_and_integers_pass_through():
    assert resolve_threads("auto") == usable_cores() == len(os.sched_getaffinity(0))
    assert resolve_threads(2) == 2
    assert resolve_threads(None) is None
    assert threads_argument("auto") == "auto" and threads_argument("3") == 3


@pytest.mark.parametrize("bad", ["two", "AUTO", 0, -1, 1.5, True])
def test_a_bad_threads_value_names_the_field_and_what_is_allowed(bad):
    with pytest.raises(ValueError, match=r"^solve\.threads=.*(allowed|range)"):
        resolve_threads(bad, "solve.threads")


def test_use_threads_auto_sets_torch_to_every_usable_core():
    previous = torch.get_num_threads()
    try:
        use_threads("auto")
        assert torch.get_num_threads() == usable_cores()
    finally:
        use_threads(previous)


def _wait_policy_after_import(env: dict[str, str]) -> str:
    code = "import oversight_rl, os; print(os.environ.get('OMP_WAIT_POLICY'))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)
    return out.stdout.strip()


def test_importing_the_package_first_makes_openmp_workers_sleep_unless_the_user_chose():
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    assert _wait_policy_after_import(env) == "PASSIVE"
    assert _wait_policy_after_import({**env, "OMP_WAIT_POLICY": "ACTIVE"}) == "ACTIVE"
