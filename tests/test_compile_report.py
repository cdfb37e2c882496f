"""The compile report's summary (tests/compile_report.py) from records made by hand."""

from __future__ import annotations

from compile_report import summary


def _compile(test: str, function: str, args: str, seconds: float) -> dict:
    return {"test": test, "function": function, "args": args, "seconds": seconds}


def test_the_summary_adds_up_and_finds_what_two_processes_both_compiled():
    records = {
        "gw0": [_compile("tests/test_a.py::t1", "kernels.fly", "(f8,)", 10.0),
                _compile("tests/test_a.py::t2", "kernels.fly", "(f4,)", 2.0)],
        "gw1": [_compile("tests/test_b.py::t", "kernels.fly", "(f8,)", 8.0),
                _compile("tests/test_b.py::t", "observe.observe", "(f8,)", 1.5)],
    }  # fmt: skip
    lines = summary(records)
    assert lines[0] == "compile report: 4 outermost compiles, 21.5 s of compiling in 2 process(es)"
    assert "       20.0   3  kernels.fly" in lines
    assert "        1.5   1  observe.observe" in lines
    assert "       12.0  tests/test_a.py" in lines
    assert "        9.5  tests/test_b.py" in lines
    # fly of (f8,) in both processes: the second compile, 8 s, was not needed.
    assert "  compiled by more than one process: 1 variant(s), 8.0 s beyond the first" in lines
    assert lines[-1] == "    kernels.fly: gw0 10.0 s, gw1 8.0 s"


def test_the_recorder_keeps_the_outermost_compile_only():
    from types import SimpleNamespace

    from compile_report import _Recorder

    def event(function):
        dispatcher = SimpleNamespace(py_func=function)
        return SimpleNamespace(data={"dispatcher": dispatcher, "args": ("float64",)})

    def outer():
        pass

    def inner():
        pass

    recorder = _Recorder()
    recorder.test = "tests/test_a.py::t"
    recorder.on_start(event(outer))
    recorder.on_start(event(inner))  # a callee compiled inside the outer compile
    recorder.on_end(event(inner))
    recorder.on_end(event(outer))
    (record,) = recorder.records
    assert record["test"] == "tests/test_a.py::t"
    assert record["function"].endswith("test_the_recorder_keeps_the_outermost_compile_only."
                                       "<locals>.outer")  # fmt: skip
    assert record["args"] == "('float64',)" and record["seconds"] >= 0.0
