"""quadsim warmup: its variants cover every example, and it flies them."""

from pathlib import Path

import numpy as np
import pytest

from quadsim._jit import layout
from quadsim.engine.kernels import fly_euler
from quadsim.io.scenario_file import load_scenario
from quadsim.sim.batch import BatchInputs
from quadsim.sim.flight_arrays import flight_arrays
from quadsim.sweep.spec import checked_flight, flight_overrides, flight_values, load_sweep
from quadsim.warmup import ALL_VARIANTS, DEFAULT_VARIANTS, warmup

ROOT = Path(__file__).resolve().parents[1]


def compiled_variant(arrays, batch: bool, vectorised: bool = False) -> tuple:
    """What numba specialises a loop on: body, the ``general`` tag, the batched loop kind
    and, for the vectorised batch only, the integrator (the others read it at run time)."""
    integrator = int(arrays.options[layout.OPT_INTEGRATOR]) if vectorised else None
    return (arrays.kernel is fly_euler, len(arrays.general), batch, vectorised, integrator)


def variant_of(variant) -> tuple:
    spec = variant.run_spec()
    arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
    vectorised = variant.batch and BatchInputs.from_flights([(arrays, spec.scenario)]).vectorised
    return compiled_variant(arrays, variant.batch, vectorised)


def example_variants() -> dict:
    """The compiled variant of each example scenario and sweep, by file name."""
    examples = {}
    for path in sorted((ROOT / "scenarios").glob("*.toml")):
        spec = load_scenario(path)
        arrays = flight_arrays(spec.preset, spec.scenario, spec.options)
        examples[path.name] = compiled_variant(arrays, batch=False)
    for path in sorted((ROOT / "sweeps").glob("*.toml")):
        spec = load_sweep(path)
        run, arrays = checked_flight(spec, flight_overrides(spec, flight_values(spec, 0, 1), 0), 0)
        vectorised = BatchInputs.from_flights([(arrays, run.scenario)]).vectorised
        examples[path.name] = compiled_variant(arrays, True, vectorised)
    return examples


def test_the_variants_cover_every_example_scenario_and_sweep():
    examples = example_variants()
    covered = {variant_of(v) for v in ALL_VARIANTS}
    missing = sorted(name for name, key in examples.items() if key not in covered)
    assert not missing, f"no warmup variant compiles what these examples fly: {missing}"
    # And no two variants compile the same, nor one that no example uses.
    assert len(covered) == len(ALL_VARIANTS)
    assert covered == set(examples.values())


def test_default_variants_are_those_of_the_seed_scenario_and_a_seed_model_sweep():
    examples = example_variants()
    assert [variant_of(v) for v in DEFAULT_VARIANTS] == [
        examples["seed.toml"],
        examples["mass_error.toml"],
    ]
    assert examples["mass_error.toml"][3]  # the vectorised loop


@pytest.mark.parametrize("variant", DEFAULT_VARIANTS, ids=lambda v: v.name)
def test_warmup_flies_each_variant(variant, monkeypatch):
    # What warmup flies is caught on its way out: the flight itself, not only the report.
    import quadsim.sim.batch as batch
    from quadsim.sim.run_spec import RunSpec

    flown = []
    simulate, fly_batch = RunSpec.simulate, batch.fly_batch
    monkeypatch.setattr(
        RunSpec, "simulate", lambda self, *a, **k: flown.append(simulate(self, *a, **k))
    )
    monkeypatch.setattr(batch, "fly_batch", lambda *a, **k: flown.append(fly_batch(*a, **k)))
    seen = []
    seconds = warmup([variant], report=lambda v, s: seen.append((v.name, s)))
    assert [name for name, _ in seen] == [variant.name]
    assert seconds >= seen[0][1] >= 0.0
    assert len(flown) == 1
    # 4 ms at 1 ms: samples 0..4; the altitude step of 1 m at 1 ms has lifted it by then.
    if variant.batch:
        # The batch keeps metrics, not trajectories: one flight, flown to its end.
        assert list(flown[0].status) == ["success"]
    else:
        z = flown[0].states[:, layout.Z]
        assert flown[0].status == "success"
        np.testing.assert_allclose(flown[0].t, [0.0, 0.001, 0.002, 0.003, 0.004], atol=1e-15)
        assert z[0] == 0.0 and z[-1] > 0.0


def test_the_environments_variant_compiles_the_step_every_task_takes(capsys):
    pytest.importorskip("gymnasium")
    from quadsim.cli import main
    from quadsim.engine import env_kernel
    from quadsim.warmup import ENVIRONMENT_VARIANTS

    assert [v.name for v in ENVIRONMENT_VARIANTS] == ["envs"]
    assert main(["warmup", "envs"]) == 0
    assert "envs:" in capsys.readouterr().out
    # Compiled (or loaded from the cache) in this process: a task made now finds it.
    assert env_kernel.step_envs.signatures
    assert main(["warmup", "--all", "--list"]) == 0
    assert capsys.readouterr().out.split()[-1] == "envs"


def test_without_gymnasium_the_environments_are_left_out_and_said_so(capsys, monkeypatch):
    import sys

    from quadsim.cli import main

    monkeypatch.setitem(sys.modules, "gymnasium", None)  # an import of it raises ImportError
    monkeypatch.setattr("quadsim.warmup.environments_available", lambda: False)
    assert main(["warmup", "envs"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'quadsim[rl]'" in err and err.count("\n") == 1
    assert main(["warmup", "--all", "--list"]) == 0
    assert "envs" not in capsys.readouterr().out.split()
