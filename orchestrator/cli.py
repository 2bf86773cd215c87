"""The ``cosim`` command line (thin: the work is in the modules it calls).

Exit codes (DESIGN.md): 0 success; 1 the study ran but failed (an FMU
error, divergence, a failing block); 2 bad input (scenario, FMU, arguments),
with a message naming the file, line or key and what would be valid;
130 interrupted (Ctrl-C; ``cosim run --resume RUN_DIR`` continues).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        self.print_usage(sys.stderr)
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(EXIT_BAD_INPUT)


def _version() -> str:
    from . import __version__
    return f"cosim (ilc-cosim) {__version__}"


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="cosim", description="ilc-cosim: co-simulation workbench for iterative "
                 "learning control of robots (FMI 2.0/3.0 FMUs, multi-rate, trials, campaigns).",
                 epilog="exit codes: 0 success, 1 the run failed (FMU error, divergence), "
                 "2 bad input (scenario, FMU, arguments), 130 interrupted. "
                 "'cosim COMMAND --help' describes each command.")
    ap.add_argument("--version", action="version", version=_version())
    sub = ap.add_subparsers(dest="cmd", required=True, parser_class=_Parser, metavar="COMMAND")

    def cmd(name, help_, description):
        return sub.add_parser(name, help=help_, description=description)

    p = cmd("build-fmus", "build the built-in FMUs (FMI 2.0 and 3.0)",
            "Compile the built-in FMUs (HydraulicJoint, ValveController, CascadePPI) in both "
            "FMI versions and print their paths. Needs a C compiler; an installed wheel "
            "already ships them.")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="output directory (default: the FMU cache)")
    p = cmd("inspect", "variables, causality, units, capabilities of an FMU",
            "Print an FMU's model description: FMI version, capabilities, every variable "
            "with causality, variability, type, unit and start value.")
    p.add_argument("fmu", type=Path, metavar="FMU", help="the .fmu archive")
    p.add_argument("--against", metavar="BUILTIN",
                   help="a port-map skeleton in the port names of this built-in model "
                        "(e.g. HydraulicJoint), for a member override replacing it")
    p = cmd("compare-units", "drive a member override and the model it replaces open loop",
            "Run both models of one member of a replicated unit (the unit's own with that "
            "member's parameters, and its members: override through the port map) alone, open "
            "loop, on the same step and chirp, and print gain, sign and delay side by side: "
            "what units cannot show (a forgotten sign).")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="the scenario YAML file")
    p.add_argument("--member", required=True, help="unit[member], e.g. joint[l_elbow_bend]")
    p.add_argument("--input", required=True, help="input port driven (scenario name, SI)")
    p.add_argument("--output", required=True, help="output port compared (scenario name, SI)")
    p.add_argument("--duration", type=float, default=1.0, help="length of each test, s")
    p.add_argument("--amplitude", type=float, default=0.05,
                   help="step height and chirp amplitude, input's SI unit")
    p = cmd("check", "validate a scenario and its FMUs; run nothing",
            "Load and check a scenario (keys, files, ports, units, causality, one writer "
            "per input), print the execution order per tick and the loop latencies, and "
            "instantiate and initialize every unit.")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="the scenario YAML file")
    p.add_argument("--no-instantiate", action="store_true",
                   help="do not instantiate and initialize the FMUs (vendor FMUs are "
                        "checked from their archive only)")
    _set_option(p)
    p = cmd("run", "run a scenario (campaign or stages)",
            "Run a scenario's campaign (trials with the between-trial blocks) or its "
            "stages into a run directory, write report.md, and print where it is. A "
            "scenario with sweep: runs its variants on Dask (an embedded cluster, or "
            "--scheduler).")
    p.add_argument("scenario", type=Path, nargs="?", metavar="SCENARIO",
                   help="the scenario YAML file (optional with --resume)")
    p.add_argument("--out", type=Path, metavar="RUN_DIR",
                   help="run directory (default: runs/<scenario name>)")
    p.add_argument("--resume", type=Path, metavar="RUN_DIR",
                   help="continue an interrupted run in RUN_DIR")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    _set_option(p)
    p.add_argument("--workers", type=int, metavar="N",
                   help="sweeps: worker processes of the embedded Dask cluster (default: "
                        "CPUs); studies: run stages that do not depend on each other at the "
                        "same time on N workers (default: one after another)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="sweeps and studies: run on an existing Dask cluster "
                        "(tcp://host:8786) instead")
    p.add_argument("--force", action="store_true",
                   help="write into a non-empty --out (removing the previous run's files), or "
                        "--resume although inputs changed")
    p = cmd("report", "figures and report.md of a run directory",
            "Write plots/*.png and report.md of a run directory; of a study directory, "
            "every stage's and the study's report.md (its report stage run again).")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run or study directory")
    p = sub.add_parser("export", help="trial files as CSV, MAT or Parquet (one file per trial "
                                      "and recorder)",
                       description="Write every finished trial of RUN_DIR (a run or a study) "
                                   "as one file per trial and recorder, time column first, "
                                   "units in the header. HDF5 stays the run format.")
    p.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run or study directory")
    fmt = p.add_mutually_exclusive_group(required=True)
    for f, what in (("csv", "CSV, header 'name (unit)'"),
                    ("mat", "MATLAB .mat (scipy.io.savemat): time, values, columns, units"),
                    ("parquet", "Parquet (pyarrow, the [data] extra), unit in field metadata")):
        fmt.add_argument(f"--{f}", dest="fmt", action="store_const", const=f, help=what)
    p.add_argument("--signals", nargs="+", metavar="SIGNAL",
                   help="only these signals (e.g. joint.theta valve.valve_cmd)")
    p.add_argument("--trials", nargs="+", type=int, metavar="INDEX",
                   help="only these trials (summary.json index)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="output directory (default: RUN_DIR/export)")
    p = cmd("schema", "print the scenario JSON Schema",
            "Print (or write) the JSON Schema of the scenario format, for editors "
            "(scenarios/scenario.schema.json).")
    p.add_argument("--out", type=Path, metavar="FILE", help="write it to FILE instead")
    p = cmd("ssp-export", "export a scenario's FMU system as an SSP archive",
            "Write the scenario's FMUs and connections as an SSP 1.0 archive (.ssp).")
    p.add_argument("scenario", type=Path, metavar="SCENARIO", help="the scenario YAML file")
    p.add_argument("out", type=Path, metavar="OUT.ssp", help="the .ssp to write")
    p = cmd("ssp-import", "print a scenario skeleton for an .ssp/.ssd",
            "Read an SSP archive or SystemStructure.ssd and print a scenario YAML skeleton "
            "with its units and connections.")
    p.add_argument("ssd", type=Path, metavar="SSP", help="the .ssp archive or .ssd file")
    p.add_argument("--extract-to", type=Path, metavar="DIR",
                   help="where the archive's FMUs are unpacked")
    p.add_argument("--out", type=Path, metavar="SCENARIO",
                   help="write the scenario here (FMU paths relative to it) instead of "
                        "printing it (paths relative to the current directory)")
    return ap


def _set_option(p) -> None:
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE[,KEY=VALUE...]",
                   help="override a value of the scenario file by its key path, e.g. "
                        "campaign.max_trials=3,units.valve.parameters.K_theta=2.0 (repeatable)")


def _err(msg: str) -> None:
    print(f"cosim: {msg}", file=sys.stderr)


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    from .units.unpack import clean_stale
    clean_stale()       # unpacked FMUs of cosim processes that were killed
    try:
        return _dispatch(a)
    except BrokenPipeError:
        # the reader went away (cosim check | head): stop quietly, as cat does. Point
        # stdout at devnull so the interpreter's final flush does not raise again.
        import os
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


def _dispatch(a) -> int:
    try:
        return {"build-fmus": _build, "inspect": _inspect, "check": _check,
                "compare-units": _compare_units, "run": _run,
                "report": _report, "export": _export, "schema": _schema, "ssp-export": _ssp_export,
                "ssp-import": _ssp_import}[a.cmd](a)
    except KeyboardInterrupt:
        _err("interrupted" + (f"; finished trials are kept, continue with: cosim run --resume "
                              f"{getattr(a, '_out', '')}" if getattr(a, "_out", None) else ""))
        return EXIT_INTERRUPTED


def _build(a) -> int:
    from fmus.build import build_all
    try:
        paths = build_all(a.out)
    except Exception as e:  # noqa: BLE001 - FmuBuildError quotes the compiler
        _err(f"build failed: {e}")
        return EXIT_FAILED
    for p in paths:
        print(p)
    return EXIT_OK


def _inspect(a) -> int:
    if not a.fmu.is_file():
        _err(f"{a.fmu}: no such file")
        return EXIT_BAD_INPUT
    try:
        from .checks.inspect import inspect_fmu
    except ImportError:
        _err("cosim inspect needs orchestrator.checks.inspect (vendor FMU support), not available yet")
        return EXIT_BAD_INPUT
    try:
        print(inspect_fmu(a.fmu))
        if a.against:
            from .checks.inspect import against_skeleton
            print(against_skeleton(a.fmu, a.against))
    except Exception as e:  # noqa: BLE001 - a corrupt archive is bad input
        _err(f"{a.fmu}: {e}")
        return EXIT_BAD_INPUT
    return EXIT_OK


def _compare_units(a) -> int:
    from .running.compare_units import compare_member
    from .scenario.types import ScenarioError
    from .units.protocol import UnitError
    try:
        scen = _load(a.scenario, instantiate=False)[0]
        _, text = compare_member(scen, a.member, a.input, a.output, duration_s=a.duration,
                                 amplitude=a.amplitude)
    except ScenarioError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except (UnitError, RuntimeError) as e:
        _err(str(e))
        return 1
    print(text)
    return EXIT_OK


def _load(path: Path, overrides=None, instantiate: bool = True):
    """(scenario, sweep or None); overrides: --set texts or recorded layers;
    instantiate=False: vendor FMUs are not probed (cosim check --no-instantiate)."""
    from .scenario.overrides import OverrideError, parse_set
    from .scenario.types import ScenarioError
    from .sweeps.expand import load_sweep
    if overrides and isinstance(overrides[0], str):
        try:
            overrides = parse_set(overrides)
        except OverrideError as e:
            raise ScenarioError([str(e)]) from None
    return load_sweep(path, overrides or None, instantiate=instantiate)


def _check(a) -> int:
    from .units.protocol import UnitError
    from .scenario.types import ScenarioError
    from .checks.report import check_report
    try:
        scen, sweep = _load(a.scenario, a.set, instantiate=not a.no_instantiate)
    except ScenarioError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    targets = [(st.name, st.scenario) for st in scen.stages] or [(None, scen)]
    done = set()
    for name, s in targets:
        if name is not None:
            print(f"== stage {name} ==")
        if id(s) in done:
            print("(same system as above)")
            continue
        done.add(id(s))
        print(check_report(s.wiring, s))
        for w in s.warnings:
            print(f"warning: {w}")
        if not a.no_instantiate:
            from .running.system import System
            from .units.unpack import FmuUnpackError
            try:
                System(s).close()
            except (UnitError, FmuUnpackError) as e:
                _err(f"{a.scenario}: {e}")
                return EXIT_BAD_INPUT
            print(f"all {len(s.wiring.instances)} unit instances instantiated and initialized")
    if sweep is not None:
        print(sweep.describe())
    print(f"{a.scenario}: ok")
    return EXIT_OK


def _run(a) -> int:
    from .campaigns.runguard import RunDirError, read_json
    overrides = a.set
    if a.resume is not None:
        if a.out is not None and a.out.resolve() != a.resume.resolve():
            _err(f"--resume {a.resume} --out {a.out}: a resumed run stays in its own directory; "
                 f"drop --out (or start a new run with --out {a.out} and no --resume)")
            return EXIT_BAD_INPUT
        man = a.resume / "manifest.json"
        study = a.resume / "study.json"
        if a.set:
            _err("--resume continues a run with the values it started with; --set is not allowed")
            return EXIT_BAD_INPUT
        try:
            if (a.resume / "sweep.json").is_file():
                mf = read_json(a.resume / "sweep.json")
            elif study.is_file():
                mf = read_json(study)
            elif man.is_file():
                mf = read_json(man)
            else:
                _err(f"{a.resume}: not a run directory (no manifest.json or study.json)")
                return EXIT_BAD_INPUT
        except RunDirError as e:
            _err(str(e))
            return EXIT_BAD_INPUT
        if a.scenario is None and not mf.get("scenario_file"):
            _err(f"{a.resume}: the manifest names no scenario file; give SCENARIO.yaml")
            return EXIT_BAD_INPUT
        path = a.scenario or Path(mf["scenario_file"])
        overrides = mf.get("overrides") or []
        out = a.resume
    else:
        if a.scenario is None:
            _err("run: give SCENARIO.yaml (or --resume RUN_DIR)")
            return EXIT_BAD_INPUT
        path = a.scenario
        out = None
    if a.workers is not None and a.workers < 1:
        _err(f"--workers {a.workers}: give at least 1")
        return EXIT_BAD_INPUT
    early = _early_cluster(a, path)
    try:
        return _run_loaded(a, path, overrides, out, early)
    finally:
        if early is not None:
            early.close()


def _early_cluster(a, path: Path):
    """A Dask cluster started now, while the scenario loads, if the run will use one:
    a sweep (its file has sweep:), or a study with --workers / --scheduler."""
    from .scenario.load import compose_file
    from .scenario.spec import get
    from .scenario.types import ScenarioError
    try:
        root = compose_file(path)[0]
    except (ScenarioError, OSError):
        return None                       # _load reports it
    if get(root, "sweep") is None and not (get(root, "stages") is not None
                                           and (a.workers or a.scheduler)):
        return None
    from .sweeps.dispatch import EarlyCluster
    return EarlyCluster(a.workers, a.scheduler)


def _run_loaded(a, path: Path, overrides, out, early) -> int:
    from .api import Scenario
    from .campaigns.runguard import RunDirError, RunLock
    from .scenario.types import ScenarioError
    try:
        spec, sweep = _load(path, overrides)
        scen = Scenario(spec)
    except ScenarioError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    a._early = early
    if out is None:
        out = a.out or Path("runs") / scen.name
    a._out = out
    if sweep is not None:
        # sweeps keep their own directory rules (one run directory per variant)
        if a.resume is None and (out / "sweep.json").is_file():
            _err(f"{out} already holds a run; continue it with --resume {out} or choose --out")
            return EXIT_BAD_INPUT
        return _run_sweep(a, spec, sweep, out)
    lock = RunLock(out)
    try:
        if out.exists() and not out.is_dir():
            raise RunDirError(f"--out {out}: is a file, not a directory; choose a directory")
        lock.acquire()
        if lock.took_over is not None:
            _err(f"note: took over the lock of {out} left by pid {lock.took_over}, which is "
                 f"no longer running")
        notes = scen.claim(out, resume=a.resume is not None, force=a.force)
    except RunDirError as e:
        lock.release()
        _err(str(e))
        return EXIT_BAD_INPUT
    for n in notes:
        _err(f"warning: {n}")
    try:
        return _run_locked(a, scen, path, out)
    finally:
        lock.release()


def _run_locked(a, scen, path, out) -> int:
    from .api import RunFailed
    from .campaigns.progress import Progress
    from .running.engine import exit_guard
    from .scenario.types import ScenarioError
    from .units.protocol import UnitError
    from .units.unpack import FmuUnpackError
    progress = Progress(quiet=a.quiet)
    progress.message(f"running {scen.name} -> {out}")
    try:
        with exit_guard(out):
            # the lock is held and the directory claimed above (Scenario.run does both itself)
            run = scen._run_claimed(out, a.resume is not None, progress, a.workers, a.scheduler,
                                    getattr(a, "_early", None))
    except RunFailed as e:
        _err(f"the run failed: {e}\n  finished trials are kept in {out}")
        return EXIT_FAILED
    except UnitError as e:
        # raised while building the system (instantiate / initialize): bad FMU or parameters
        _err(f"{path}: {e}")
        return EXIT_BAD_INPUT
    except (ScenarioError, FmuUnpackError) as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except SystemExit as e:
        # a Python unit or block called sys.exit(): the run did not finish
        _err(f"the run was ended by sys.exit({e.code!r}) from a unit or block, not by cosim; "
             f"the run is unfinished: finished trials are kept in {out} "
             f"(cosim run --resume {out})")
        return EXIT_FAILED
    except OSError as e:
        from .campaigns.runguard import disk_full_message
        _err(disk_full_message(e, out))
        return EXIT_BAD_INPUT
    except Exception:  # noqa: BLE001 - a bug or an unforeseen failure: the study failed
        import traceback
        traceback.print_exc()
        _err(f"the run failed with an internal error (above); finished trials are kept in {out}")
        return EXIT_FAILED
    finally:
        progress.close()
    report = out / "report.md"
    if not scen.spec.stages or not report.is_file():   # a study's report stage writes its own
        report = run.report()
    if scen.spec.stages:
        progress.message(stage_times_text(out))
    progress.message(f"done: {report}")
    return EXIT_OK


def stage_times_text(out: Path) -> str:
    """``stage wall times: choreography 0.3 s, ... (study 12.4 s)`` from study.json."""
    import json
    doc = json.loads((out / "study.json").read_text())
    parts = [f"{e['name']} {e['wall_time_s']:.1f} s" if e.get("wall_time_s") is not None
             else f"{e['name']} ({e['status']})" for e in doc.get("stages", [])]
    return f"stage wall times: {', '.join(parts)} (study {doc.get('wall_time_s', 0.0):.1f} s)"


def _run_sweep(a, scen, sweep, out: Path) -> int:
    from .sweeps.dispatch import run_sweep
    from .sweeps.plots import write_plots
    if not a.quiet:
        print(f"running {scen.name} -> {out}\n{sweep.describe()}", file=sys.stderr)
    from .campaigns.runguard import RunDirError, RunLock
    try:
        # one cosim process per sweep directory: two would run the same variants into it
        with RunLock(out):
            r = run_sweep(scen, sweep, out, workers=a.workers, scheduler=a.scheduler,
                          quiet=a.quiet, cluster=getattr(a, "_early", None))
    except RunDirError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except OSError as e:             # a scheduler address that does not answer
        _err(f"--scheduler {a.scheduler}: {e}")
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        # sweep.json has the finished variants (run_sweep wrote it): their figures and a
        # report that counts the missing ones, then the interrupt's own exit. The cluster
        # is closed first (run_sweep's own is; an early one here, closing twice is a
        # no-op), so that its workers do not compete with the figures for the cores
        if getattr(a, "_early", None) is not None:
            a._early.close()
        try:
            files = write_plots(out)
            if not a.quiet:
                print(f"interrupted: figures and report.md of the finished variants: "
                      f"{files[-1]}", file=sys.stderr)
        except Exception as e:  # noqa: BLE001 - the interrupt, not a plot, decides the exit
            _err(f"interrupted; the partial report could not be written: "
                 f"{type(e).__name__}: {e}")
        raise
    for p in write_plots(out):
        if not a.quiet:
            print(p, file=sys.stderr)
    if r.n_failed:
        _err(f"{r.n_failed} of {r.n_variants} variants failed (messages in {out / 'sweep.json'});"
             f" the {r.n_done} finished are kept")
        return EXIT_FAILED
    if not a.quiet:
        print(f"done: {r.n_done} variants in {r.wall_time_s:.1f} s; {out / 'sweep.csv'}",
              file=sys.stderr)
    return EXIT_OK


def _report(a) -> int:
    from .campaigns.report import write_report
    from .campaigns.runguard import RunDirError, read_json
    if not (a.run_dir / "summary.json").is_file() and not (a.run_dir / "study.json").is_file():
        _err(f"{a.run_dir}: not a run directory (no summary.json or study.json)")
        return EXIT_BAD_INPUT
    try:
        for name in ("study.json", "summary.json"):
            if (a.run_dir / name).is_file():
                read_json(a.run_dir / name)
        notes: list[str] = []
        for p in write_report(a.run_dir, notes):
            print(p)
        for n in notes:
            _err(f"note: {n}")
    except RunDirError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except (OSError, ValueError, KeyError) as e:
        # a summary that parses but misses keys, an unreadable trial file, a read-only plots/
        _err(f"{a.run_dir}: cannot write the report: {type(e).__name__}: {e}")
        return EXIT_BAD_INPUT
    return EXIT_OK


def _export(a) -> int:
    from .api import MissingExtraError
    from .export import export_run
    if not (a.run_dir / "summary.json").is_file() and not (a.run_dir / "study.json").is_file():
        _err(f"{a.run_dir}: not a run directory (no summary.json or study.json)")
        return EXIT_BAD_INPUT
    try:
        paths = export_run(a.run_dir, a.fmt, a.out, a.signals, a.trials)
    except (ValueError, MissingExtraError) as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    for p in paths:
        print(p)
    return EXIT_OK


def _schema(a) -> int:
    from .scenario.schema import json_schema
    text = json.dumps(json_schema(), indent=2) + "\n"
    if a.out:
        try:
            a.out.write_text(text)
        except OSError as e:
            _err(f"schema --out {a.out}: {e.strerror or e} (the folder must exist and be "
                 f"writable)")
            return EXIT_BAD_INPUT
    else:
        print(text, end="")
    return EXIT_OK


def _ssp_export(a) -> int:
    from .scenario.types import ScenarioError
    from .formats.ssp import SspError, export_ssp, system_from_scenario
    try:
        scen = _load(a.scenario)[0]
        print(export_ssp(system_from_scenario(scen), a.out))
    except (ScenarioError, SspError) as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    except OSError as e:
        _err(f"ssp-export {a.out}: {e.strerror or e} ({e.filename or a.out}); choose a "
             f"writable place")
        return EXIT_BAD_INPUT
    return EXIT_OK


def _ssp_import(a) -> int:
    from .formats.ssp import SspError, import_ssd
    if not a.ssd.is_file():
        _err(f"{a.ssd}: no such file")
        return EXIT_BAD_INPUT
    try:
        if a.out is not None:
            a.out.parent.mkdir(parents=True, exist_ok=True)
            a.out.write_text(import_ssd(a.ssd, a.extract_to, a.out.parent))
            print(a.out)
        else:
            print(import_ssd(a.ssd, a.extract_to), end="")
    except SspError as e:
        _err(str(e))
        return EXIT_BAD_INPUT
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
