"""What each ``quadsim`` command does: one function per command (:data:`COMMANDS`), from the
parsed arguments to the exit status."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import sys
import time
from pathlib import Path

from quadsim._util import outputs, signals
from quadsim._util.files import check_writable_dir
from quadsim.cli.common import (
    EXIT_FLIGHT_FAILED,
    EXIT_NOT_MET,
    SCHEMA_MARK,
    TUNE_MARK,
    WORKER_MEMORY,
    WORKERS_PER_CORE,
    UsageError,
)
from quadsim.physics.params import PRESET_NAMES
from quadsim.sim.result import STATUS_LANDED


def _run_identify(args: argparse.Namespace) -> int:
    from quadsim.logs.fitted_vehicle import identify_log
    from quadsim.report.log_figures import (
        is_replay_figure,
        replay_error_figure,
        write_replay_figure,
    )

    start = time.perf_counter()
    figure = None if args.figure is None else Path(args.figure)
    if figure is not None and (
        figure.suffix != ".png" or (figure.exists() and not is_replay_figure(figure))
    ):
        raise ValueError(
            f"--figure: {args.figure!r} must be a new .png file or one quadsim identify wrote"
        )
    argv = f"quadsim identify {args.log} --vehicle {args.vehicle} --out {args.out}"
    argv += f" --mass {args.mass:g}" if args.mass is not None else ""
    done = identify_log(args.log, args.vehicle, args.out, mass=args.mass, argv=argv)
    found = done.identification
    print(f"fitted on {found.samples} samples, t = {found.fit_span[0]:.3f} to "
          f"{found.fit_span[1]:.3f} s")  # fmt: skip
    for estimate in found.estimates.values():
        mark = "fitted" if estimate.determined else "kept  "
        print(f"  {mark} {estimate.name} = {estimate.value:.6g}   ({estimate.reason})")
    if done.validation_error is not None:
        print(f"no validation: {done.validation_error}")
    else:
        print(f"replay on the held-out part ({done.after.starts.size} windows), RMS error:")
        print("before (the base vehicle):\n" + done.before.table())
        print("after (the fitted vehicle):\n" + done.after.table())
        if figure is not None:
            replays = {f"base: {args.vehicle}": done.before, "fitted": done.after}
            title = (
                f"{args.log}: the model replayed on the held-out {done.after.starts.size} windows"
            )
            write_replay_figure(replay_error_figure(replays, title=title), figure)
            print(f"wrote {figure}")
    print(f"wrote {done.path} in {time.perf_counter() - start:.1f} s")
    return 0


def _run_log(args: argparse.Namespace) -> int:
    from quadsim.logs.importing import import_log
    from quadsim.report.run_outputs import run_folder_entries

    start = time.perf_counter()
    with outputs.folder_lock(args.out, command="log") as out_dir:
        outputs.claim_folder(out_dir, run_folder_entries(out_dir), command="log")
        with outputs.replacing_folder(out_dir) as temporary:
            written = import_log(args.log, temporary, rate=args.rate, column_map=args.map)
    print(f"wrote {len(written)} files under {out_dir} in {time.perf_counter() - start:.2f} s")
    return 0


def _run_allan(args: argparse.Namespace) -> int:
    from quadsim.analysis.allan import allan_deviation, fit_noise, noise_toml
    from quadsim.io.sensor_record import read_sensor_record
    from quadsim.report.allan_figure import allan_figure, is_allan_figure, write_allan_figure

    # The output is checked before the record is read: bad input writes nothing.
    out = None
    if args.out is not None:
        if Path(args.out).suffix.lower() != ".png":
            raise UsageError(f"--out {args.out!r}: the file name must end in .png")
        out = outputs.claim_file(args.out, is_allan_figure, command="allan", force=args.force)
    record = read_sensor_record(args.record, args.column)
    deviation = allan_deviation(record.values, record.rate)
    fit = fit_noise(deviation)
    print(
        f"{record.path}: {record.column}, {deviation.samples} samples at {record.rate:.6g} Hz, "
        f"tau {deviation.tau[0]:.4g}-{deviation.tau[-1]:.4g} s"
    )
    for name, term in (
        ("noise density N", fit.noise_density),
        ("bias instability B", fit.bias_instability),
        ("random walk K", fit.random_walk),
    ):
        shown = f"{term.value:.4g}" if term.value is not None else f"not determined: {term.reason}"
        print(f"  {name}: {shown}")
    print()
    sys.stdout.write(noise_toml(fit, unit=args.unit))
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        title = f"{record.path.name}: {record.column} at {record.rate:.6g} Hz"
        write_allan_figure(allan_figure(deviation, fit, unit=args.unit, title=title), out)
        print(f"wrote {out}")
    return 0


def _run_vehicles(args) -> int:
    from quadsim.report import vehicles

    if args.file is not None:
        from quadsim.physics.vehicles import read_vehicle_file

        if args.name is not None:
            raise ValueError("vehicles: give NAME or --file, not both")
        print(vehicles.format_vehicle(read_vehicle_file(args.file)))
        return 0
    print(vehicles.format_list() if args.name is None else vehicles.format_vehicle(args.name))
    return 0


def _run_schema(args) -> int:
    from quadsim.io import doc_tables, json_schema
    from quadsim.sweep import data

    out = None
    if args.out is not None:
        mark = outputs.file_with_marker(SCHEMA_MARK.encode())
        out = outputs.claim_file(args.out, mark, command="schema", force=args.force)
    if args.markdown:
        text = doc_tables.markdown(data.DOC_TABLES if args.sweep else None) + "\n"
        if out is not None:  # the mark a later --out recognises, invisible in the rendered page
            text = f"<!-- {SCHEMA_MARK} --markdown -->\n" + text
    else:
        declared = (data.SWEEP_SPEC, "quadsim sweep spec") if args.sweep else ()
        document = {"$comment": f"{SCHEMA_MARK}; do not edit", **json_schema.json_schema(*declared)}
        text = json.dumps(document, indent=2, ensure_ascii=False) + "\n"
    if out is None:
        sys.stdout.write(text)
        return 0
    from quadsim._util.files import atomic_open

    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_open(out) as handle:
        handle.write(text)
    print(f"wrote {out}")
    return 0


def _size(bytes_: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if bytes_ < 1024 or unit == "GiB":
            return f"{bytes_:.0f} {unit}" if unit == "B" else f"{bytes_:.1f} {unit}"
        bytes_ /= 1024
    raise AssertionError  # pragma: no cover


def _run_report(args: argparse.Namespace) -> int:
    from quadsim.io.run_folder import REPORT_FILE, is_run_folder
    from quadsim.report.html import check_output, require_view_extra, run_report, write_page
    from quadsim.sweep.html import is_sweep_folder, sweep_report

    # The folder, the output and plotly are checked before anything is read or built.
    folder = Path(args.folder)
    if not folder.is_dir():
        raise UsageError(f"report: {args.folder!r} is not a folder")
    if is_run_folder(folder):
        build = run_report
    elif is_sweep_folder(folder):
        build = sweep_report
    else:
        inside = sorted(p.name for p in folder.iterdir() if p.is_dir() and is_run_folder(p))
        hint = f"; its folders {', '.join(inside)} do: give one" if inside else ""
        raise UsageError(
            f"report: {args.folder!r} holds no trajectory.csv (a run's folder) nor "
            f"summary.json with flights.parquet or flights.csv (a sweep's folder){hint}"
        )
    if args.overlay is not None:
        if build is not run_report:
            raise UsageError(
                f"report: --overlay draws a run over a run; {args.folder!r} is a sweep's folder"
            )
        if not Path(args.overlay).is_dir():
            raise UsageError(f"report: --overlay {args.overlay!r} is not a folder")
        if not is_run_folder(args.overlay):
            raise UsageError(
                f"report: --overlay {args.overlay!r} holds no trajectory.csv: not a run's folder"
            )
        build = functools.partial(run_report, overlay=args.overlay)
    out = check_output(args.out if args.out is not None else folder / REPORT_FILE, force=args.force)
    require_view_extra()
    start = time.perf_counter()
    with outputs.lock_if_inside(folder, out, command="report"):
        text = build(folder)
        write_page(text, out)
    elapsed = time.perf_counter() - start
    print(f"wrote {out} ({_size(out.stat().st_size)}) in {elapsed:.2f} s")
    return 0


def _run_cache(args: argparse.Namespace) -> int:
    from quadsim._jit import cache as compile_cache

    if args.all and not args.clear:
        raise UsageError("--all goes with --clear (quadsim cache --clear --all)")
    location = compile_cache.LOCATION
    if args.clear:
        cleared = compile_cache.clear_cache(everywhere=args.all)
        where = ", ".join(f"{root} ({source})" for source, root in cleared.roots)
        print(f"removed {cleared.files} files ({_size(cleared.freed)}) of compiled code in {where}")
        for folder, foreign in cleared.kept:
            names = ", ".join(path.relative_to(folder).as_posix() for path in foreign[:3])
            more = f" and {len(foreign) - 3} more" if len(foreign) > 3 else ""
            print(f"kept {folder}: it holds what quadsim did not write ({names}{more})")
        return 0
    kept = "" if location.persistent else " (temporary: removed when the process ends)"
    print(f"compiled code of this version: {location.path} ({location.source}){kept}")
    print(f"key {location.key}: every source file, numba, llvmlite, Python and the processor")
    cleared_roots = {root for _, root in compile_cache.clear_roots()}
    every = cleared_roots == {root for _, root in compile_cache.candidate_roots()}
    note = "" if every else "; --clear --all every one"
    print(f"folders considered, most preferred first ('quadsim cache --clear' clears *{note}):")
    for source, root in compile_cache.candidate_roots():
        mark = "*" if root in cleared_roots else " "
        refused = compile_cache.REFUSED.get(root)
        why = f"  (not used: {refused})" if refused else ""
        print(f"  {mark} {source:<18} {root}{why}")
    folders = compile_cache.cache_folders()
    for folder in folders:
        mark = "this version" if folder.current else "older version"
        print(f"  {_size(folder.size):>10}  {folder.path}  ({mark})")
    legacy = compile_cache.legacy_files()
    legacy_size = sum(path.stat().st_size for path in legacy)
    if legacy:
        print(f"  {_size(legacy_size):>10}  {len(legacy)} files of the older in-tree cache")
    total = sum(folder.size for folder in folders) + legacy_size
    print(f"total {_size(total)}; 'quadsim cache --clear' removes what it holds under *")
    return 0


def _run_clean(args: argparse.Namespace) -> int:
    from quadsim._util.files import remove_stale

    root = Path(args.folder)
    if not root.is_dir() or root.is_symlink():
        raise UsageError(f"clean: {args.folder!r} is not a folder")
    removed = []
    for folder, _, _ in os.walk(root):
        removed += remove_stale(Path(folder)) + outputs.remove_stale_locks(Path(folder))
    for path in removed:
        print(f"removed {path}")
    print(f"removed {len(removed)} temporary or lock files that a killed quadsim left")
    return 0


def _run_warmup(args: argparse.Namespace) -> int:
    from quadsim.warmup import (
        ALL_VARIANTS,
        DEFAULT_VARIANTS,
        ENVIRONMENT_VARIANTS,
        environments_available,
        warmup,
    )

    variants = ALL_VARIANTS if args.all else DEFAULT_VARIANTS
    if args.all and environments_available():
        variants += ENVIRONMENT_VARIANTS
    elif args.all and not args.list:
        print("the environments' step is left out: pip install 'quadsim[rl]' to warm it up too")
    if args.variants:
        by_name = {variant.name: variant for variant in ALL_VARIANTS + ENVIRONMENT_VARIANTS}
        unknown = [name for name in args.variants if name not in by_name]
        if unknown:
            raise UsageError(
                f"warmup: no variant {unknown[0]!r}; the variants are {', '.join(by_name)}"
            )
        variants = tuple(by_name[name] for name in args.variants)
    if args.list:
        for variant in variants:
            print(variant.name)
        return 0
    print(f"compiling {len(variants)} variants (each is loaded from the cache if compiled already)")
    total = warmup(variants, report=lambda v, seconds: print(f"  {v.name}: {seconds:.1f} s"))
    print(f"ready in {total:.1f} s")
    return 0


def _run_reproduce(args: argparse.Namespace) -> int:
    from quadsim.report.reproduce import (
        format_table,
        reproduce,
        reproduce_folder_entries,
        write_outputs,
    )

    check_writable_dir(args.out, "--out")
    names = PRESET_NAMES if args.preset == "all" else (args.preset,)
    start = time.perf_counter()
    with outputs.folder_lock(args.out, command="reproduce") as out_dir:
        own = reproduce_folder_entries(args.out)
        outputs.claim_folder(out_dir, own, command="reproduce")
        outcomes = reproduce(names)
        with outputs.replacing_folder(out_dir) as temporary:
            written = write_outputs(outcomes, temporary)
    written = [out_dir / path.relative_to(temporary) for path in written]
    print(format_table(outcomes))
    for outcome in outcomes:
        print(f"{outcome.preset.name}: {outcome.result.message}")
    elapsed = time.perf_counter() - start
    print(f"wrote {len(written)} files under {out_dir} in {elapsed:.2f} s")
    return 0


def _run_scenario(args: argparse.Namespace) -> int:
    from quadsim.io.run_folder import RUN_OUTPUT_ROOT
    from quadsim.io.scenario_file import load_scenario

    # Both checks come before the flight: a bad file or folder writes nothing.
    if args.vehicle is not None:
        from quadsim.physics.vehicles import vehicle

        try:
            vehicle(args.vehicle)
        except ValueError as error:
            raise UsageError(f"--vehicle: {error}") from None
    spec = load_scenario(args.scenario, vehicle=args.vehicle)
    out = args.out if args.out is not None else Path(RUN_OUTPUT_ROOT) / spec.name
    # The folder is checked and locked before the flight; a second run into it is refused
    # at once, and the new files replace the old ones together.
    check_writable_dir(out, "--out")
    # Imported once the input is known good: matplotlib, which the figures need, takes
    # about 0.5 s to import, half of what a refused input would wait.
    from quadsim.analysis.measure import fly
    from quadsim.report.run_outputs import format_run_summary, run_folder_entries, write_run

    start = time.perf_counter()
    with outputs.folder_lock(out, command="run") as out_dir:
        outputs.claim_folder(out_dir, run_folder_entries(out_dir), command="run")
        outcome = fly(spec)
        with outputs.replacing_folder(out_dir) as temporary:
            written = write_run(outcome, temporary, source=args.scenario)
    written = [out_dir / path.relative_to(temporary) for path in written]
    print(format_run_summary(outcome))
    elapsed = time.perf_counter() - start
    print(f"wrote {len(written)} files under {out_dir} in {elapsed:.2f} s")
    # A landing ends a flight as planned; any other early stop is a failure.
    if not outcome.result.success and outcome.result.status != STATUS_LANDED:
        print(
            f"quadsim: flight stopped early ({outcome.result.status}): {outcome.result.message}",
            file=sys.stderr,
        )
        return EXIT_FLIGHT_FAILED
    return 0


def _run_animate(args: argparse.Namespace) -> int:
    from quadsim.report import animation
    from quadsim.report.scene import load_run

    if not 1 <= args.fps <= animation.MAX_FPS:
        raise UsageError(f"--fps must be from 1 to {animation.MAX_FPS}, got {args.fps}")
    if not 0.0 < args.speed < float("inf"):
        raise UsageError(f"--speed must be a positive number of s per s, got {args.speed:g}")
    out = args.out if args.out is not None else Path(args.run_dir) / animation.DEFAULT_FILE
    suffix = Path(out).suffix.lower()
    if suffix not in animation.FORMATS:
        raise UsageError(
            f"--out {str(out)!r}: the file name must end in {' or '.join(animation.FORMATS)}"
        )
    if suffix == ".gif" and args.fps > animation.MAX_GIF_FPS:
        raise UsageError(
            f"--fps {args.fps}: a GIF plays at most {animation.MAX_GIF_FPS} frames/s "
            "(its delays are hundredths of a second); write an .mp4 or lower --fps"
        )
    # Everything is checked before the first frame: bad input writes nothing.
    with outputs.lock_if_inside(args.run_dir, out, command="animate"):
        run = load_run(args.run_dir)
        target = outputs.claim_file(
            out, animation.is_animation_file, command="animate", force=args.force
        )
        frames = animation.planned_frames(run, args.fps, args.speed, suffix)
        if suffix == ".mp4":
            animation.ffmpeg_executable()
        for note in run.notes:
            print(f"note: {note}")
        target.parent.mkdir(parents=True, exist_ok=True)
        rendered = animation.render(
            run, target, args.fps, args.speed, progress=animation.ProgressBar(sys.stderr)
        )
    scale = "to scale" if rendered.scale < 1.0 + 1e-9 else f"drawn {rendered.scale:.3g}x"
    print(
        f"wrote {target}: {frames} frames at {args.fps} frames/s ({frames / args.fps:.2f} s of "
        f"video, {run.duration:g} s flown at speed {args.speed:g}), vehicle {scale}, "
        f"rendered in {rendered.seconds:.1f} s ({rendered.frames_per_second:.1f} frames/s)"
    )
    return 0


def _changed_options(options) -> list[str]:
    """Fields of ``options`` that differ from the seed's model."""
    from quadsim.sim.options import ModelOptions

    default = ModelOptions()
    return [
        field.name
        for field in dataclasses.fields(options)
        if getattr(options, field.name) != getattr(default, field.name)
    ]


def _run_linearize(args: argparse.Namespace) -> int:
    from quadsim.analysis.linearisation import (
        channel_loops,
        format_channel_loops,
        format_linearization,
        linearize,
    )
    from quadsim.io.scenario_file import load_scenario

    spec = load_scenario(args.scenario)
    chosen = spec.preset
    linearization = linearize(chosen)
    vehicle = chosen.vehicle
    print(
        f"{spec.name}: preset {chosen.name}, linearised at hover (all states 0, "
        f"U1 = m g = {vehicle.mass * vehicle.g:.6g} N, U2 = U3 = U4 = 0)"
    )
    print("model: the seed's Euler-angle rigid body, eqs. (16), (19), (24); ideal actuator")
    changed = [name for name in _changed_options(spec.options) if name != "controller"]
    if changed:
        print(f"note: not linearised: the scenario's {', '.join(changed)}")
    print()
    print(format_linearization(linearization))
    print()
    if spec.options.controller != "seed-pd":
        print(
            f"no closed loops printed: the scenario's controller is "
            f"{spec.options.controller!r}, not the seed's PD ('seed-pd')"
        )
        return 0
    print(
        f"closed loops of the seed PD at hover (continuous-time idealisation, "
        f"{chosen.thrust_law.value} thrust law):"
    )
    print(format_channel_loops(channel_loops(chosen)))
    return 0


def _run_tune(args: argparse.Namespace) -> int:
    from quadsim.analysis.tuning import (
        format_tune_result,
        parse_targets,
        select_channel,
        tunable_controller,
    )
    from quadsim.analysis.tuning import tune as tune_gains
    from quadsim.io.scenario_file import load_scenario

    # Everything is checked before the first flight: bad input costs no search.
    spec = load_scenario(args.scenario)
    targets = parse_targets(args.target)
    tunable_controller(spec.options.controller)
    channel = select_channel(spec, args.channel)
    out = None
    if args.out is not None:
        mark = outputs.file_with_marker(f'"generator": "{TUNE_MARK}"'.encode())
        out = outputs.claim_file(args.out, mark, command="tune", force=args.force)
    start = time.perf_counter()
    result = tune_gains(spec, targets, channel=channel)
    elapsed = time.perf_counter() - start
    print(f"{spec.name}: tuning {channel} ({result.controller}) for {args.target}")
    print()
    print(format_tune_result(result))
    print()
    verdict = "met" if result.met else "NOT met: the gains above are the best found"
    print(f"specification {verdict} ({result.evaluations} flights in {elapsed:.2f} s)")
    if out is not None:
        from quadsim._util.files import atomic_open

        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_open(out) as handle:
            document = {"generator": TUNE_MARK, "scenario_file": args.scenario}
            json.dump({**document, **result.as_dict()}, handle, indent=2)
            handle.write("\n")
        print(f"wrote {out}")
    if not result.met:
        missed = ", ".join(
            f"{t} (best {getattr(result.metrics, t.metric):.4g})"
            for t in result.targets
            if not t.met(result.metrics)
        )
        print(f"quadsim: specification not met: {missed}", file=sys.stderr)
        return EXIT_NOT_MET
    return 0


def _check_workers(workers: int) -> None:
    """Refuse a number of local worker processes this machine cannot hold, before any start."""
    from quadsim.sim.memory import available_memory, format_size

    cores = os.cpu_count() or 1
    most = WORKERS_PER_CORE * cores
    if not 1 <= workers <= most:
        raise UsageError(
            f"--workers must be from 1 to {most} ({WORKERS_PER_CORE} per core of this machine's "
            f"{cores}), got {workers}; a larger cluster is one --scheduler away"
        )
    available = available_memory()
    if available is not None and workers * WORKER_MEMORY > available:
        raise UsageError(
            f"--workers {workers}: each worker process takes about "
            f"{format_size(WORKER_MEMORY)}, and only {format_size(available)} of memory is "
            f"available; at most {max(1, available // WORKER_MEMORY)} fit"
        )


def _run_sweep(args: argparse.Namespace) -> int:
    from quadsim.sweep import require_sweep_extra

    require_sweep_extra()
    from quadsim.sweep.cluster import SCHEDULER_TIMEOUT, ChunkError
    from quadsim.sweep.runner import (
        Progress,
        SweepInterrupted,
        default_out,
        format_summary,
        run_sweep,
    )
    from quadsim.sweep.spec import load_sweep

    if args.workers is not None:
        _check_workers(args.workers)
    timeout = SCHEDULER_TIMEOUT if args.scheduler_timeout is None else args.scheduler_timeout
    if args.scheduler_timeout is not None and args.scheduler is None:
        raise UsageError("--scheduler-timeout needs --scheduler")
    if not (timeout > 0 and timeout < float("inf")):
        raise UsageError(f"--scheduler-timeout must be a positive number of s, got {timeout:g}")
    # The folder's path before the spec (whose check builds flights), then the spec, the
    # work's size, the folder's content and the cluster: all before the first flight.
    if args.out is not None:
        check_writable_dir(args.out, "--out")
    spec = load_sweep(args.spec)
    out = args.out if args.out is not None else default_out(spec)
    try:
        with outputs.folder_lock(out, command="sweep"):
            result = run_sweep(
                spec,
                out,
                workers=args.workers,
                scheduler=args.scheduler,
                resume=args.resume,
                progress=Progress(sys.stderr),
                timeout=timeout,
            )
    except SweepInterrupted as stop:
        print(
            f"quadsim: interrupted: {stop.done} of {stop.total} chunks done in {stop.out}; "
            "run the same command with --resume to continue",
            file=sys.stderr,
        )
        return signals.exit_status()
    except ChunkError as error:
        print(f"quadsim: error: {error}", file=sys.stderr)
        return EXIT_FLIGHT_FAILED
    print(format_summary(result))
    return 0


COMMANDS = {
    "reproduce": _run_reproduce,
    "run": _run_scenario,
    "linearize": _run_linearize,
    "tune": _run_tune,
    "sweep": _run_sweep,
    "animate": _run_animate,
    "report": _run_report,
    "cache": _run_cache,
    "clean": _run_clean,
    "warmup": _run_warmup,
    "vehicles": _run_vehicles,
    "identify": _run_identify,
    "schema": _run_schema,
    "allan": _run_allan,
    "log": _run_log,
}
