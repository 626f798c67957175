"""The ``taff`` command: one argparse subcommand per job of the testbed.

To add a subcommand, write a function ``_add_<name>(subparsers)`` that creates its
parser with ``help=`` (one line, shown by ``taff --help``) and ``description=``
(shown by ``taff <name> --help``), adds its arguments and sets
``handler=<function(args) -> int exit code>``; then list it in :data:`SUBCOMMANDS`.
Import heavy modules inside the handler, so that ``taff --help`` stays instant.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from collections.abc import Callable, Sequence
from pathlib import Path


def _add_build(subparsers: argparse._SubParsersAction) -> None:
    from master.fmutools import build  # light: pythonfmu and fmpy are imported only when building

    parser = subparsers.add_parser(
        "build",
        help="build fmus/{orbit,gnss,taff}.fmu (only those whose sources changed)",
        description=(
            "Build the FMUs with pythonfmu (each in its own subprocess), add units, output\n"
            "dependencies and InitialUnknowns to each modelDescription.xml, validate them with\n"
            "fmpy validate and fmutool -check, and install them in fmus/.  An FMU is rebuilt\n"
            "only when what determines it changed (its package, fmu_support, the modelDescription\n"
            "post-processor, the native loader, pythonfmu's version), unless --force is given."),
        epilog="example: taff build            # all FMUs that are stale\n"
               "         taff build --force taff\n"
               "         taff build --standalone     # fmus/taff-standalone.fmu: no Python needed on the host (docs/hosts.md)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    build.add_arguments(parser)
    parser.add_argument("--standalone", action="store_true",
                        help="make fmus/taff-standalone.fmu: a C shim and the flight software frozen with its interpreter "
                             "and numpy (needs pip install -e \".[standalone]\" and a C compiler)")
    parser.add_argument("--link-only", action="store_true",
                        help="with --standalone: no frozen target inside (the FMU then needs target_address; no PyInstaller needed)")
    parser.set_defaults(handler=_build)


def _build(args: argparse.Namespace) -> int:
    from master.fmutools import build

    if not args.standalone:
        if args.link_only:
            print("taff build: --link-only goes with --standalone", file=sys.stderr)
            return 2
        return build.run_from_args(args)
    return _build_standalone(args)


def _build_standalone(args: argparse.Namespace) -> int:
    """``taff build --standalone``: fmus/taff.fmu (its modelDescription), the frozen target, the shim, the FMU."""
    import time

    from master.fmutools.build import FMU_DIR, REPO_ROOT, ensure_built

    log = lambda msg: print(f"taff build: {msg}", flush=True)  # noqa: E731
    t0 = time.monotonic()
    work = REPO_ROOT / "build" / "standalone"
    try:
        from master.fmutools.standalone import StandaloneBuildError, build_standalone

        taff = ensure_built("taff", force=args.force, log=log)
        frozen = None
        if not args.link_only:
            from master.fmutools.freeze import freeze_target, launcher_script

            log("freezing the target with PyInstaller (one folder; a minute or two)")
            frozen = freeze_target(launcher_script("taff_target", work / "freeze"), work / "dist", work_dir=work / "freeze", log=log)
        out = build_standalone(taff_fmu=taff, out=FMU_DIR / "taff-standalone.fmu", frozen_target=frozen, work_dir=work / "shim", log=log)
    except (StandaloneBuildError, RuntimeError, OSError) as exc:
        print(f"taff build: cannot build the standalone FMU: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    log(f"{out.relative_to(REPO_ROOT) if out.is_relative_to(REPO_ROOT) else out}: {out.stat().st_size / 1e6:.1f} MB zipped, "
        f"{time.monotonic() - t0:.0f} s in all")
    return 0


def _scenario_or_none(command: str, name: str | None, days: float | None = None, fmus: Sequence[str] = ()):
    """The validated scenario (with ``days`` and the ``--fmu UNIT=FILE`` given), or None after
    printing the one-line reason."""
    from master.experiment.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(name)
        scenario = scenario if days is None else scenario.with_days(days)
        units = _fmu_units(fmus)
        return scenario.with_units(units) if units else scenario
    except ScenarioError as exc:
        print(f"taff {command}: {exc}", file=sys.stderr)
        return None


def _fmu_units(fmus: Sequence[str]) -> dict[str, str]:
    """``--fmu UNIT=FILE.fmu`` options as ``{unit: path}`` (the paths checked by :meth:`Scenario.with_units`)."""
    from master.experiment.scenario import ScenarioError

    units = {}
    for item in fmus:
        unit, sep, path = item.partition("=")
        if not sep or not unit or not path:
            raise ScenarioError(f"--fmu {item}: expected UNIT=FILE.fmu (units: orbit, gnss, taff)")
        units[unit] = path
    return units


def _plan_or_none(command: str, scenario):
    """The run plan of a scenario, or None after printing one line per problem of an FMU given
    for a unit (nothing is instantiated)."""
    from master.experiment.foreign import UnitRefused
    from master.experiment.plan import RunPlan

    try:
        plan = RunPlan.from_scenario(scenario)
    except UnitRefused as exc:
        _print_refused(command, exc)
        return None
    for unit, check in plan.foreign.items():
        shown = ", ".join(check.not_fed[:4]) + (", ..." if len(check.not_fed) > 4 else "")
        not_fed = f"; {len(check.not_fed)} inputs not fed (it has none of that name; summary.json lists them): {shown}" if check.not_fed else ""
        defaults = f"; set to the interface's default: {', '.join(check.defaults_set)}" if check.defaults_set else ""
        print(f"taff {command}: {unit} unit: {check.path} ({check.model_name}, GUID {check.guid}, sha256 {check.sha256[:16]}...) "
              f"in place of fmus/{unit}.fmu{not_fed}{defaults}", file=sys.stderr)
    return plan


def _print_refused(command: str, exc) -> None:
    """One line per problem of a refused FMU (:class:`master.experiment.foreign.UnitRefused`), then the count."""
    for line in exc.problems:
        print(f"taff {command}: {line}", file=sys.stderr)
    print(f"taff {command}: {len(exc.problems)} problem(s): nothing was started (taff check-fmu UNIT FILE.fmu shows the whole table)",
          file=sys.stderr)


def _add_fmu_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--fmu", action="append", default=[], metavar="UNIT=FILE.fmu",
                        help="run FILE.fmu in the place of UNIT (orbit, gnss or taff) instead of the project's build, "
                             "after checking it against the unit's interface (taff check-fmu); repeatable; "
                             "overrides the scenario's [units]")


def _run(args: argparse.Namespace) -> int:
    from master import api
    from master.results.timeseries import CSV_NAME, SERIES_DIR

    scenario = _scenario_or_none("run", args.scenario, args.days, args.fmu)
    if scenario is None:
        return 2
    plan = _plan_or_none("run", scenario)
    if plan is None:
        return 2
    out = args.out or f"runs/{scenario.name}"
    problem = _link_problem(args, plan)
    if problem:
        print(f"taff run: {problem}", file=sys.stderr)
        return 2

    def started(plan) -> None:
        print(f"taff run: {scenario.name}, {scenario.days:g} days ({scenario.steps} steps of 10 s) -> {out}", file=sys.stderr)
        if args.target:
            print(f"taff run: flight software on the target {args.target}", file=sys.stderr)
        if args.realtime:
            print(f"taff run: paced at x{args.realtime:g} real time ({10.0 / args.realtime:g} s a step)", file=sys.stderr)
        if plan.checkpoint_blocker():
            print(f"taff run: checkpoints off: {plan.checkpoint_blocker()}", file=sys.stderr)
        for note in scenario.data_notes():
            print(f"taff run: {note} (summary.json data_notes)", file=sys.stderr)

    try:
        result = api.run(plan, out=out, quiet=args.quiet, resume=args.resume, csv=args.csv, on_start=started,
                         command=" ".join(["taff", "run", *(sys.argv[2:] if len(sys.argv) > 2 else [])]),
                         log=lambda line: print(f"taff run: {line}", file=sys.stderr), target=args.target,
                         token_file=args.token_file, link_timeout_s=args.link_timeout, realtime=args.realtime,
                         max_misses=args.max_misses)
    except api.CheckpointError as exc:
        print(f"taff run: cannot resume: {exc}", file=sys.stderr)
        return 2
    s = _numbers(result.summary)
    if result.status != "completed":
        print(f"taff run: {s.get('message')}", file=sys.stderr)
    if "navigation_rms" in s:
        nav, ctl = s["navigation_rms"], s["relative_position_error"]["control"]
        mean = s.get("navigation_rms_mean_truth", {})
        against_mean = f" (mean truth {mean['da']:.2f} / {mean['de']:.2f} / {mean['di']:.2f} / {mean['du']:.2f} m)" if mean else ""
        print(
            f"navigation RMS Da {nav['da']:.2f} m, a|De| {nav['de']:.2f} m, a|Di| {nav['di']:.2f} m, aDu {nav['du']:.2f} m{against_mean}; "
            f"control R {ctl['r'][0]:.1f} +- {ctl['r'][1]:.1f} m, T {ctl['t'][0]:.1f} +- {ctl['t'][1]:.1f} m; "
            f"{s['maneuvers']['count']} maneuvers, {1000 * s['maneuvers']['dv_total']:.1f} mm/s; wall {s['wall_time_s']:.1f} s",
            file=sys.stderr,
        )
    refused = s.get("telecommands_refused", {})
    if refused.get("count"):
        times = ", ".join(f"{t:.0f}" for t in refused["at_s"])
        print(f"taff run: the flight software refused {refused['count']} telecommand set(s), at t = {times} s "
              "(flag TELECOMMAND_REFUSED; the previous set stayed in force)", file=sys.stderr)
    written = f"{SERIES_DIR}/" + (f", {CSV_NAME}" if (result.out_dir / CSV_NAME).is_file() and args.csv else "")
    print(f"results: {result.out_dir}/{written}, timing/, events.parquet, summary.json, report.md, fig7.png, fig8.png, errors.png", file=sys.stderr)
    return {"completed": 0, "interrupted": 130}.get(result.status, 1)


def _link_problem(args: argparse.Namespace, plan) -> str:
    """Why the options of the link and of real time cannot be used as given ("" when they can)."""
    if args.target and "taff" in plan.foreign:
        return "--target runs the project's flight software on a target: it cannot be combined with a foreign taff FMU (--fmu taff=...)"
    if args.target:
        from taff_target.server import parse_address

        try:
            parse_address(args.target)
        except ValueError as exc:
            return f"--target: {exc}"
    if args.token_file and not Path(args.token_file).is_file():
        return f"--token-file {args.token_file}: no such file"
    if args.realtime is not None and not args.realtime > 0:
        return f"--realtime {args.realtime:g}: must be a positive factor (1 is real time, 100 is 100 ms a step)"
    if args.max_misses is not None and args.max_misses < 0:
        return f"--max-misses {args.max_misses}: must be >= 0"
    if not args.link_timeout > 0:
        return f"--link-timeout {args.link_timeout:g}: must be > 0 s"
    return ""


def _numbers(tree):
    """summary.json's tree with None (a figure that is no number) as nan, for printing."""
    if isinstance(tree, dict):
        return {k: _numbers(v) for k, v in tree.items()}
    if isinstance(tree, list):
        return [_numbers(v) for v in tree]
    return float("nan") if tree is None else tree


def _add_run(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run",
        help="run a scenario (default: tandemx_n3, the paper's 10-day N = 3 case)",
        description=(
            "Run a scenario of scenarios/ (by name or path) through the three FMUs: a progress bar with\n"
            "simulated time and speed; the time series written as it goes (timeseries/, Parquet: a part every\n"
            "simulated hour, kept when the run stops or is killed, one file at the end); summary.json;\n"
            "report.md; fig7.png, errors.png.  --csv also writes timeseries.csv (taff export-csv does it later)."),
        epilog="example: taff run                               # tandemx_n3, 10 days, into runs/tandemx_n3\n"
               "         taff run tandemx_n15 --out runs/n15 --days 2\n"
               "         taff run --out runs/tandemx_n3 --resume runs/tandemx_n3   # after a crash or Ctrl-C\n"
               "         taff run --days 0.5 --fmu taff=my_flight_software.fmu --out runs/mine\n"
               "         taff run --target 127.0.0.1:7300 --realtime 100   # the flight software on `taff target`, 100 ms a step",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("scenario", nargs="?", default=None, help="scenario name in scenarios/ or a .toml path (default: tandemx_n3)")
    parser.add_argument("--out", default=None, help="output directory (default: runs/<scenario name>)")
    parser.add_argument("--days", type=float, default=None, help="simulated days, overriding the scenario's")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--csv", action="store_true", help="also write the time series as timeseries.csv (as taff export-csv)")
    parser.add_argument("--resume", metavar="DIR", default=None,
                        help="continue the run in DIR from its checkpoint (written at every completed orbit; same scenario; --out may be DIR)")
    _add_fmu_option(parser)
    link = parser.add_argument_group("the flight software on a target computer (docs/hil.md)")
    link.add_argument("--target", metavar="HOST:PORT", default=None, help="run the flight software on a running `taff target` at HOST:PORT")
    link.add_argument("--token-file", metavar="FILE", default=None, help="the target's shared secret (needed when it has one)")
    link.add_argument("--link-timeout", metavar="S", type=float, default=5.0,
                      help="a reply later than this (s) is a lost link: the run stops, its record kept (default 5)")
    link.add_argument("--realtime", metavar="FACTOR", type=float, default=None,
                      help="pace the loop at FACTOR times wall-clock speed (1: real time, 10 s a step; 100: 100 ms a step)")
    link.add_argument("--max-misses", metavar="N", type=int, default=None,
                      help="with --realtime: stop after more than N deadline misses (default: go on, counting them)")
    parser.set_defaults(handler=_run)


def _report(args: argparse.Namespace) -> int:
    from master.reports.run_report import write_report

    from master.results.timeseries import SeriesError

    try:
        path = write_report(args.run_dir)
    except FileNotFoundError as exc:
        print(f"taff report: {args.run_dir} is not a run directory ({exc.filename} missing)", file=sys.stderr)
        return 2
    except SeriesError as exc:
        print(f"taff report: {args.run_dir} is not a run directory ({exc})", file=sys.stderr)
        return 2
    print(path)
    return 0


def _add_report(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "report",
        help="write report.md and the plots of a run directory from its time series",
        description="Recompute the paper's Tables 1 and 2 from DIR/timeseries/ and DIR/summary.json, beside the paper's figures; write DIR/report.md, fig7.png, errors.png.",
    )
    parser.add_argument("run_dir", metavar="DIR", help="a directory written by 'taff run'")
    parser.set_defaults(handler=_report)


def _events(args: argparse.Namespace) -> int:
    from master.results.events import EVENTS_FILE, event_time_text, read_events, severity_at_least

    run_dir = Path(args.run_dir)
    if not (run_dir / EVENTS_FILE).is_file():
        why = "not a run directory" if not (run_dir / "summary.json").is_file() else f"a run without {EVENTS_FILE} (written by an older version)"
        print(f"taff events: {run_dir}: {why}", file=sys.stderr)
        return 2
    try:
        events = severity_at_least(read_events(run_dir), args.severity)
    except ValueError as exc:
        print(f"taff events: {exc}", file=sys.stderr)
        return 2
    if args.name:
        names = {n.upper() for n in args.name}
        events = [e for e in events if e.name in names]
    for e in events:
        print(f"{event_time_text(e.t_s)}  {e.severity:<11}  {e.name:<25}  {e.text}")
    print(f"{len(events)} events", file=sys.stderr)
    return 0


def _add_events(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "events",
        help="print the flight software's events of a run directory",
        description=(
            "Print DIR/events.parquet: what the flight software decided, one line per event (time as day and\n"
            "hh:mm:ss since the scenario's epoch, severity, name, text).  Severities, lowest first: diagnostic,\n"
            "activity_lo, activity_hi, warning_lo, warning_hi, fatal; the events are declared in docs/taff.md."),
        epilog="example: taff events runs/tandemx_n3\n"
               "         taff events runs/tandemx_n3 --severity warning_lo    # warnings and worse\n"
               "         taff events runs/tandemx_n3 --name COMMAND_ISSUED",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dir", metavar="DIR", help="a directory written by 'taff run'")
    parser.add_argument("--severity", metavar="S", default=None, help="only events of severity S and above")
    parser.add_argument("--name", metavar="NAME", action="append", default=[], help="only events of this name (repeatable)")
    parser.set_defaults(handler=_events)


def _export_csv(args: argparse.Namespace) -> int:
    from master.results.timeseries import CSV_NAME, SeriesError, write_csv

    run_dir = Path(args.run_dir)
    out = Path(args.out) if args.out else run_dir / CSV_NAME
    try:
        path = write_csv(out, run_dir)
    except (SeriesError, OSError) as exc:
        print(f"taff export-csv: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


def _add_export_csv(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export-csv",
        help="write the time series of a run directory as one CSV file",
        description=(
            "Write DIR/timeseries/ (the run's Parquet record) as a CSV file: a header of the column names, a row per\n"
            "10 s step, Reals as their shortest round-trip text (exact on reading), Integers and Booleans as ints,\n"
            "missing values as nan.  The columns' units and meanings are in docs/interfaces.md."),
        epilog="example: taff export-csv runs/tandemx_n3                 # runs/tandemx_n3/timeseries.csv\n"
               "         taff export-csv runs/tandemx_n3 --out n3.csv",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run_dir", metavar="DIR", help="a directory written by 'taff run'")
    parser.add_argument("--out", default=None, metavar="FILE.csv", help="output file (default: DIR/timeseries.csv)")
    parser.set_defaults(handler=_export_csv)


def _export_ssp(args: argparse.Namespace) -> int:
    from master.export.ssp import SspExportError, export_ssp

    scenario = _scenario_or_none("export-ssp", args.scenario, fmus=args.fmu)
    if scenario is None:
        return 2
    plan = _plan_or_none("export-ssp", scenario)
    if plan is None:
        return 2
    out = args.out or f"{scenario.name}.ssp"
    try:
        path = export_ssp(plan, out)
    except SspExportError as exc:
        print(f"taff export-ssp: {exc}", file=sys.stderr)
        return 1
    print(path)
    return 0


def _add_export_ssp(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "export-ssp",
        help="write the testbed of a scenario as an SSP 1.0 file (three FMUs, connections, parameters)",
        description=(
            "Write an SSP 1.0 file: SystemStructure.ssd with the components orbit, gnss, taff, their\n"
            "connectors and the connections of master/experiment/connections.py; the FMUs under resources/; the\n"
            "start values the fmpy master sets (the run plan: parameters, seeds, sensor faults, initial\n"
            "telecommands) as resources/<unit>.ssv parameter bindings.\n"
            "Validated against the SSP 1.0 schemas shipped with fmpy; readable by fmpy.ssp.ssd.read_ssd."),
        epilog="example: taff export-ssp --out testbed.ssp          # tandemx_n3\n"
               "         taff export-ssp tandemx_n15 --out n15.ssp",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("scenario", nargs="?", default=None, help="scenario name in scenarios/ or a .toml path (default: tandemx_n3)")
    parser.add_argument("--out", default=None, metavar="FILE.ssp", help="output file (default: <scenario name>.ssp)")
    _add_fmu_option(parser)
    parser.set_defaults(handler=_export_ssp)


def _check_fmu(args: argparse.Namespace) -> int:
    from master.experiment.foreign import check_fmu
    from master.experiment.schema import INTERFACES

    if args.unit not in INTERFACES:
        print(f"taff check-fmu: unknown unit {args.unit!r} (units: {', '.join(INTERFACES)})", file=sys.stderr)
        return 2
    start_values = {}
    if args.scenario is not None:
        from master.experiment.plan import RunPlan

        scenario = _scenario_or_none("check-fmu", args.scenario)
        if scenario is None:
            return 2
        start_values = RunPlan.from_scenario(dataclasses.replace(scenario, units={})).start_values[args.unit]
    check = check_fmu(args.unit, args.file, start_values=start_values)
    print(check.table())
    against = f" with scenario {args.scenario}" if args.scenario is not None else ""
    if check.ok:
        state = "" if check.can_checkpoint else " (without checkpoints: it cannot get, set and serialize its state)"
        print(f"taff check-fmu: {args.file} can run in the {args.unit} unit's place{against}{state}", file=sys.stderr)
        return 0
    for line in check.problems:
        print(f"taff check-fmu: {args.file}: {line}", file=sys.stderr)
    print(f"taff check-fmu: {args.file} cannot run in the {args.unit} unit's place{against}: {len(check.problems)} problem(s)", file=sys.stderr)
    return 2


def _add_check_fmu(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "check-fmu",
        help="check an FMU against a unit's interface: can it run in the testbed in that unit's place?",
        description=(
            "Read FILE.fmu's modelDescription.xml (nothing is instantiated) and compare it with the interface of\n"
            "UNIT (orbit, gnss or taff; docs/interfaces.md): every output and every required input present with\n"
            "the interface's type, causality, a usable variability and the unit; the inputs it lacks that the\n"
            "testbed can do without (not fed), the parameters it lacks or the testbed does not know; the\n"
            "co-simulation capabilities the master relies on (FMI 2.0 Co-Simulation, a binary for this platform,\n"
            "a fixed 10 s step; state get/set and serialization for the checkpoints, optional).  Prints the\n"
            "table; exit 0 when it can run in the testbed, 2 otherwise, one line per problem.\n"
            "With --scenario, also checks that the scenario's values for UNIT can be set on it."),
        epilog="example: taff check-fmu taff my_flight_software.fmu\n"
               "         taff check-fmu orbit my_propagator.fmu --scenario tandemx_n15\n"
               "then:    taff run --fmu taff=my_flight_software.fmu --out runs/mine",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("unit", metavar="UNIT", help="orbit, gnss or taff")
    parser.add_argument("file", metavar="FILE.fmu", help="the FMU to check")
    parser.add_argument("--scenario", default=None, help="also check the values this scenario sets on UNIT (name in scenarios/ or a .toml path)")
    parser.set_defaults(handler=_check_fmu)


def _montecarlo(args: argparse.Namespace) -> int:
    from master.campaigns.montecarlo import CampaignError, run_campaign

    scenario = _scenario_or_none("montecarlo", args.scenario, args.days, args.fmu)
    if scenario is None or _plan_or_none("montecarlo", scenario) is None:  # its [units] and --fmu checked before any worker starts
        return 2
    where = f"scheduler {args.scheduler}" if args.scheduler else f"local cluster of {args.workers} worker processes"
    print(f"taff montecarlo: {scenario.name}, {args.runs} runs of {scenario.days:g} days on a {where} -> {args.out}", file=sys.stderr)
    command = " ".join(["taff montecarlo", *([args.scenario] if args.scenario else []), f"--runs {args.runs}",
                        *([f"--scheduler {args.scheduler}"] if args.scheduler else [f"--workers {args.workers}"]),
                        *([f"--days {args.days:g}"] if args.days is not None else []), *(f"--fmu {f}" for f in args.fmu),
                        f"--out {args.out}"])
    try:
        result = run_campaign(scenario, args.out, runs=args.runs, workers=args.workers, scheduler=args.scheduler,
                              progress=not args.quiet, command=command)
    except CampaignError as exc:
        print(f"taff montecarlo: {exc}", file=sys.stderr)
        return 2
    c = result.campaign
    print(f"taff montecarlo: {c['completed']} of {args.runs} runs completed ({len(result.executed)} run now, "
          f"{len(result.skipped)} already done), {len(c['failed'])} failed", file=sys.stderr)
    for f in c["failed"]:
        print(f"  failed: {f['name']} seed {f['seed']}: {f['message']}", file=sys.stderr)
    if result.status == "interrupted":
        print("taff montecarlo: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    print(f"results: {args.out}/campaign.md, campaign.json, hist_*.png, runs/", file=sys.stderr)
    return 0 if not c["failed"] and not c["missing"] else 1


def _add_montecarlo(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "montecarlo",
        help="run a Monte Carlo campaign of a scenario on Dask (local cluster or --scheduler), resumable",
        description=(
            "Run M runs of a scenario with seeds derived from the scenario seed and the run number, and the\n"
            "parameter dispersions of its [montecarlo] section (master/campaigns/dispersion.py), on a Dask LocalCluster of\n"
            "W single-threaded worker processes or on an existing scheduler.  Each run is written to\n"
            "DIR/runs/run_XXXX/ as it finishes; a run that fails is reported with its seed and the others go on;\n"
            "the same command again resumes (runs whose summary.json says completed are not redone).  Writes\n"
            "DIR/campaign.json, campaign.md and hist_*.png: distributions of Tables 1 and 2 and of the dv budget,\n"
            "the worst runs.  Workers of a remote cluster need this project installed (they build the FMUs).\n"
            "--fmu UNIT=FILE.fmu (or the scenario's [units]) runs FILE.fmu in the unit's place in every run,\n"
            "after checking it against the unit's interface before any worker starts; on a remote cluster\n"
            "FILE must be readable at the same path on every worker."),
        epilog="example: taff montecarlo tandemx_n3 --runs 50 --days 2 --out runs/mc_n3\n"
               "         taff montecarlo tandemx_n3 --runs 200 --scheduler tcp://10.0.0.5:8786 --out /shared/mc\n"
               "         taff montecarlo tandemx_n3 --runs 20 --days 1 --fmu taff=my_flight_software.fmu --out runs/mc_mine",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("scenario", nargs="?", default=None, help="scenario name in scenarios/ or a .toml path (default: tandemx_n3)")
    parser.add_argument("--runs", type=int, required=True, metavar="M", help="number of runs")
    parser.add_argument("--workers", type=int, default=2, metavar="W", help="worker processes of the local cluster (default 2)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS", help="address of an existing Dask scheduler (tcp://host:port)")
    parser.add_argument("--days", type=float, default=None, help="simulated days of each run, overriding the scenario's")
    parser.add_argument("--out", required=True, metavar="DIR", help="campaign directory (resumed if it holds this campaign)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_fmu_option(parser)  # the FILE must be readable at the same path on every worker
    parser.set_defaults(handler=_montecarlo)


def _faults(args: argparse.Namespace) -> int:
    from master.campaigns.fault_campaign import FAULT_DIR, fault_scenarios, run_campaign, table_markdown
    from master.experiment.foreign import UnitRefused
    from master.experiment.scenario import ScenarioError

    paths = fault_scenarios()
    if args.only:
        paths = [FAULT_DIR / f"{name}.toml" for name in args.only]
    out = Path(args.out)
    try:
        rows = run_campaign(out, days=args.days, paths=paths, quiet=True, log=lambda m: print(m, file=sys.stderr),
                            units=_fmu_units(args.fmu))
    except ScenarioError as exc:
        print(f"taff faults: {exc}", file=sys.stderr)
        return 2
    except UnitRefused as exc:
        _print_refused("faults", exc)
        return 2
    command = " ".join(["taff", *(sys.argv[1:] if len(sys.argv) > 1 else ["faults"])])
    text = f"# Fault campaign\n\nMade by `{command}`; definitions of the columns in docs/faults.md.\n\n" + table_markdown(rows)
    out.mkdir(parents=True, exist_ok=True)
    (out / "faults.md").write_text(text)
    print(text)
    failed = [r for r in rows if not r.passed]
    print(f"taff faults: {len(rows)} faults, {len(failed)} failed; table in {out / 'faults.md'}", file=sys.stderr)
    return 1 if failed else 0


def _add_faults(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "faults",
        help="run every fault scenario of scenarios/faults/ and write the table of what TAFF did",
        description=(
            "Run each scenario of scenarios/faults/ (and its fault-free reference once) and write\n"
            "DIR/faults.md: per fault what the unit did, the peak control error during and after it,\n"
            "the time to recover, the maneuvers commanded while invalid (must be 0) and the check of\n"
            "the behaviour docs/faults.md expects.  Exit code 1 when a check fails."),
        epilog="example: taff faults --out runs/faults\n"
               "         taff faults --days 0.5 --only isl_outage outlier\n"
               "         taff faults --days 0.5 --fmu taff=my_flight_software.fmu   # the campaign on your flight software",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--days", type=float, default=None, help="simulated days of each scenario, overriding theirs")
    parser.add_argument("--out", default="runs/faults", help="output directory (default: runs/faults)")
    parser.add_argument("--only", nargs="+", metavar="NAME", default=None, help="only these scenarios of scenarios/faults/ (file stems)")
    _add_fmu_option(parser)
    parser.set_defaults(handler=_faults)


def _target(args: argparse.Namespace) -> int:
    from taff_target.server import run

    return run(args)


def _add_target(subparsers: argparse._SubParsersAction) -> None:
    from taff_target.server import build_parser

    parser = subparsers.add_parser(
        "target",
        help="run the flight software as a process of its own: the target computer of the paper's testbed",
        description=("Serve the TAFF unit over TCP (CCSDS Space Packets, docs/hil.md), one client at a time: `taff run --target`\n"
                     "or the standalone FMU with its parameter target_address.  Binds 127.0.0.1 by default; another\n"
                     "address needs --allow-remote and --token-file.  Malformed packets are refused and logged; the\n"
                     "target stays up for the next client."),
        epilog="example: taff target                                  # 127.0.0.1:7300\n"
               "         taff target --listen 0.0.0.0:7300 --allow-remote --token-file secret.txt",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    build_parser(parser)
    parser.set_defaults(handler=_target)


SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_build,
    _add_run,
    _add_target,
    _add_report,
    _add_events,
    _add_export_csv,
    _add_export_ssp,
    _add_check_fmu,
    _add_faults,
    _add_montecarlo,
)
"""Each adds one subcommand to the ``taff`` parser; ``taff --help`` lists them in this order."""


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="taff",
        description="TAFF co-simulation testbed: build the FMUs, run scenarios, report results.",
        epilog="run 'taff <command> --help' for the options of a command",
    )
    subparsers = parser.add_subparsers(title="commands", metavar="<command>", dest="command")
    for add in SUBCOMMANDS:
        add(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taff`` console script; returns the exit code."""
    parser = make_parser()
    args = parser.parse_args(argv)
    if getattr(args, "handler", None) is None:
        parser.print_help(sys.stderr)
        return 2
    from master.fmutools.build import BuildError

    try:
        return int(args.handler(args) or 0)
    except BuildError as exc:  # a unit's FMU cannot be built here: what is missing, in one line
        print(f"taff {args.command}: cannot build the FMUs: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
