"""Draw docs/figures/monte_carlo/*.png and print the numbers docs/monte_carlo.md quotes.

Run after the two sweeps (docs/monte_carlo.md)::

    quadsim sweep sweeps/monte_carlo_pd.toml
    quadsim sweep sweeps/monte_carlo_pid.toml
    python docs/monte_carlo_figure.py [out/sweeps]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from quadsim.sweep.spec import load_sweep
from quadsim.sweep.store import column_kinds, read_table

ROOT = Path(__file__).resolve().parents[1]
CONTROLLERS = (("monte_carlo_pd", "seed PD"), ("monte_carlo_pid", "PID"))
NOMINAL_MASS = 0.65  # kg, what both controllers assume (scenarios/gusty_*.toml)


def table_of(sweeps: Path, name: str) -> dict:
    spec = load_sweep(ROOT / "sweeps" / f"{name}.toml")
    return read_table(sweeps / name / "flights.parquet", "parquet", column_kinds(spec))


def main() -> None:
    sweeps = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "out" / "sweeps"
    tables = {label: table_of(sweeps, name) for name, label in CONTROLLERS}
    figure = Figure(figsize=(9.0, 3.6), dpi=100)
    settling_ax, error_ax = figure.subplots(1, 2)
    edges = np.linspace(0.0, 20.0, 41)
    for label, table in tables.items():
        settling = table["altitude_settling_time"]
        settled = np.isfinite(settling)
        final = np.abs(table["altitude_final_error"])
        print(
            f"{label}: {settled.sum()} of {settling.size} flights settled within 2 % "
            f"({100 * settled.mean():.1f} %); settling time median "
            f"{np.median(settling[settled]) if settled.any() else float('nan'):.3f} s, "
            f"95th percentile "
            f"{np.percentile(settling[settled], 95) if settled.any() else float('nan'):.3f} s; "
            f"|final altitude error| median {np.median(final):.4f} m, max {final.max():.4f} m; "
            f"status {sorted(set(table['status']))}"
        )
        settling_ax.hist(settling[settled], bins=edges, alpha=0.6,
                         label=f"{label}: {100 * settled.mean():.1f} % settled")  # fmt: skip
        error_ax.scatter(table["vehicle.mass"] / NOMINAL_MASS, table["altitude_final_error"],
                         s=4, label=label)  # fmt: skip
    settling_ax.set_xlabel("altitude settling time, 2 % of the step (s)")
    settling_ax.set_ylabel("flights")
    settling_ax.legend()
    error_ax.set_xlabel("mass / assumed mass")
    error_ax.set_ylabel("altitude error at t = 20 s (m)")
    error_ax.legend()
    figure.suptitle("1000 vehicles, mass +-20 %, inertia +-30 %, gusty wind")
    figure.tight_layout()
    out = ROOT / "docs" / "figures" / "monte_carlo" / "pd_vs_pid.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
