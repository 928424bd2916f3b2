"""Native solver output capture, panics and Ctrl-C (solvers/_native.py)."""

from __future__ import annotations

import os
import signal
import time

import pytest

import pictl
import solvers
from solvers._native import NativeFailure, captured_output, interrupts_noted, run_native


class FakePanic(BaseException):
    """Stands in for pyo3_runtime.PanicException (a BaseException)."""


def test_native_writes_to_both_descriptors_are_captured(capfd: pytest.CaptureFixture[str]) -> None:
    with captured_output() as printed:
        os.write(1, b"banner on fd 1\n")
        os.write(2, b"backtrace on fd 2\n")
    assert "banner on fd 1" in printed.text and "backtrace on fd 2" in printed.text
    out, err = capfd.readouterr()
    assert "banner" not in out and "backtrace" not in err


def test_a_panic_becomes_a_native_failure_with_the_output() -> None:
    def boom() -> None:
        os.write(2, b"thread panicked at index out of bounds\n")
        raise FakePanic("index out of bounds")

    with pytest.raises(NativeFailure, match="Clarabel failed \\(FakePanic: index out of bounds\\)") as info:
        run_native(boom, what="Clarabel")
    assert "panicked" in info.value.output


def test_keyboard_interrupt_passes_through_run_native() -> None:
    def interrupted() -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_native(interrupted)


def test_an_interrupt_swallowed_by_native_code_is_raised_afterwards() -> None:
    def swallowing_solver() -> str:
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.5)
        except KeyboardInterrupt:
            return "failed start"  # what IPOPT does with it
        return "finished"

    with pytest.raises(KeyboardInterrupt), interrupts_noted() as note:
        assert swallowing_solver() == "failed start"
        assert note.count == 1
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


@pytest.mark.slow
def test_ctrl_c_stops_a_casadi_multistart_at_once(monkeypatch: pytest.MonkeyPatch) -> None:
    # a state, not a clock: SIGINT arrives inside the third IPOPT start; no fourth start runs
    import solvers.casadi.solve as casadi_solve

    real = casadi_solve.run_start
    calls: list[int] = []

    def counting(*args: object, **kwargs: object) -> object:
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)  # lands while this start runs (IPOPT swallows it)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(casadi_solve, "run_start", counting)
    loop = pictl.random_loop(12, 3, seed=1, spectral_radius=0.9)
    with pytest.raises(KeyboardInterrupt):
        solvers.maximize(loop, pictl.PI(2) - 0.1 * pictl.StatePower(), backend="casadi", starts=400)
    assert len(calls) == 3
