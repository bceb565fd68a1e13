"""The first-run warm-up's list of kernels (cli.warmup_kernels) is what the commands really call,
in the order they call it: recorded again from a demo's own calls, it must equal the list."""

from __future__ import annotations

import os

import pytest

from conftest import run_command
from firefly_vlp.cli import warmup_kernels
from firefly_vlp.localize import METHODS, get_localizer, is_causal


def test_the_list_is_what_a_demo_and_an_evaluate_call_first_in_that_order() -> None:
    demo = [m for m in METHODS if is_causal(get_localizer(m))]  # as cmd_demo runs them
    runs = [warmup_kernels.SIMULATE, f"{','.join(demo)} loo", f"{','.join(METHODS)} none"]
    done = run_command(warmup_kernels.record_command(runs), timeout_s=600.0, env=os.environ)
    assert done.returncode == 0, done.stderr
    calls = warmup_kernels.read_calls(done.stdout)
    jobs = [
        warmup_kernels.SIMULATE,
        *(warmup_kernels.job(m, True) for m in demo),
        *(warmup_kernels.job(m, False) for m in METHODS),
    ]
    # One process for all: each pair at its first call, as a command's warm-up orders them.
    expected = warmup_kernels.order(jobs)
    assert [entry for _, entry in calls] == expected, (
        "the kernels the commands call first changed: rewrite the list with "
        "`python -m firefly_vlp.cli.warmup_kernels`"
    )
    assert len(expected) >= 20  # the simulator's, every method's, the smoother's pass
    assert {run for run, _ in calls} == set(runs)  # the simulator's kernels, each run's own


def test_every_entry_names_a_kernel_and_its_signature() -> None:
    lists = warmup_kernels.recorded()
    assert set(lists) == set(warmup_kernels.jobs())
    for entry in warmup_kernels.order(list(lists)):
        dispatcher, signature = warmup_kernels.resolve(entry)
        assert warmup_kernels.function_name(dispatcher) == entry[1]
        assert tuple(repr(arg) for arg in signature) == entry[2]


def test_a_kernel_gone_is_an_error_not_a_guess() -> None:
    with pytest.raises(AttributeError):
        warmup_kernels.resolve(("firefly_vlp.localize.compiled.swarm:no_such_kernel", "x", ()))
    with pytest.raises(TypeError):
        warmup_kernels.resolve(("firefly_vlp.localize.compiled.swarm:np", "x", ()))  # a module
