"""The ``mgemu`` command line.

    mgemu run astro_landing [--set controller.C=[0,0,0.1,0,0,0]] [--out run.mcap] [--json]
    mgemu serve [--host 127.0.0.1] [--port 8080] [--rig sim|kinematic|fake-hardware|hardware]
                [--foxglove] [--foxglove-port 8765]
    mgemu export run.mcap --csv DIR
    mgemu report run.mcap [more.mcap ...] --out DIR
    mgemu recover cut.mcap --out fixed.mcap
    mgemu sweep astro_landing --key sensor.delay_s --values 0,0.005,0.01,0.02 \
        [--compare controller.delay_compensation.mode=off,passivity] [--out DIR]
    mgemu sweep astro_landing --vary sensor.delay_s=0:0.02:5 --vary tilt_deg=0:20:3 \
        [--method grid|lhs] [--engine local|ray [--address ADDR]] [--out DIR]
    mgemu find-landing astro_landing --vary approach_velocity=0.02:0.3 \
        --vary pitch_deg=-20:20 --out DIR [--engine ray] [--samples N]
    mgemu report DIR            (a find-landing result directory)
    mgemu list

Exit status: 0 done; 1 a check failed (``check-bridge``); 2 a user mistake (bad config
value, unknown experiment, unreadable file: one clear line, never a traceback); 3 ``run``:
the run faulted (the summary lists the faults, its metrics stop at the first); 130
interrupted.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from app import config as config_mod
from app.errors import EmulatorError
from app.recording.live import DEFAULT_PORT as DEFAULT_FOXGLOVE_PORT
from app.types.results import RunSummary, to_builtins

log = logging.getLogger("mgemu")


def _progress_bar(label: str):
    state = {"last": -1}

    def show(frac: float) -> None:
        pct = int(frac * 100)
        if pct == state["last"] or not sys.stderr.isatty() and pct % 10 and pct != 100:
            return
        state["last"] = pct
        bar = "#" * (pct // 4)
        end = "\n" if pct >= 100 else "\r"
        sys.stderr.write(f"{label} [{bar:<25}] {pct:3d}%{end}")
        sys.stderr.flush()

    return show


def _fmt(v: Any, unit: str) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and not math.isfinite(v):
        return str(v)
    return f"{v:.4g} {unit}".strip()


ROWS = [
    ("impact_time", "impact time", "s"),
    ("approach_velocity", "approach velocity", "m/s"),
    ("rebound_velocity", "rebound velocity", "m/s"),
    ("restitution", "restitution (rebound/approach)", ""),
    ("peak_force", "peak contact force", "N"),
    ("contact_duration", "contact duration", "s"),
]


def format_summary(summary: RunSummary) -> str:
    """The emulated run beside the reference run, as a text table."""
    emu, ref = summary.emulation, summary.reference
    lines = [
        f"experiment: {summary.experiment}",
        f"{'':32s}{'emulation':>16s}{'reference':>16s}",
    ]
    for key, label, unit in ROWS:
        lines.append(
            f"{label:32s}{_fmt(getattr(emu, key), unit):>16s}{_fmt(getattr(ref, key), unit):>16s}"
        )
    e, r = emu.restitution, ref.restitution
    if e is not None and r:
        lines.append(f"{'restitution error':32s}{100 * (e - r) / r:>15.1f}%")
    lines += _safety_lines(summary)
    resp = summary.response
    if resp is not None:
        lines.append(
            f"free response along {resp.axis} (emulated mass {summary.emulated_mass_kg:.3g} kg):"
        )
        lines.append(f"{'':32s}{'emulation':>16s}{'closed form':>16s}")
        for key, label, unit in (
            ("damping_ratio", "damping ratio", ""),
            ("period_s", "period", "s"),
        ):
            vals = [_fmt(getattr(d, key), unit) for d in (resp.emulation, resp.closed_form)]
            lines.append(f"{label:32s}" + "".join(f"{v:>16s}" for v in vals))
    return "\n".join(lines)


def _safety_lines(summary: RunSummary) -> list[str]:
    """The safety state, each fault and, when not valid, why."""
    safety = summary.safety
    faults = ", ".join(f"{f.reason} at {f.t_s:.3f} s" for f in safety.faults) or "no faults"
    lines = [f"{'safety':32s}{safety.final_state} ({faults})"]
    lines.append(f"{'valid':32s}{'yes' if summary.valid else 'no'}")
    lines += [f"  not valid: {why}" for why in summary.invalid]
    return lines


EXIT_FAULTED = 3
"""``mgemu run``'s exit status when the run faulted."""


def cmd_run(args: argparse.Namespace) -> int:
    from app.experiments.runner import run_experiment

    cfg = config_mod.load(args.experiment, args.set, values={"loop.pacing": "free"})
    out = None
    if not args.no_log:
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = Path(args.out) if args.out else Path("runs") / f"{cfg.experiment.name}-{stamp}.mcap"
    progress = None if args.json or args.quiet else _progress_bar(cfg.experiment.name)
    result = run_experiment(cfg, out, progress)
    if args.json:
        print(json.dumps(to_builtins(result.summary)))
    else:
        print(format_summary(result.summary))
        if out is not None:
            print(f"session log: {out}")
    return EXIT_FAULTED if result.summary.safety.faulted else 0


def cmd_list(args: argparse.Namespace) -> int:
    names = config_mod.list_experiments()
    if not names:
        raise EmulatorError(
            f"no experiment presets in {config_mod.config_dir() / 'experiments'}; "
            f"point ${config_mod.CONFIG_DIR_ENV} at a directory with default.yaml and "
            "experiments/*.yaml"
        )
    for name in names:
        cfg = config_mod.load(name)
        print(f"{name:20s} {cfg.experiment.description}")
    return 0


def _open_log(path: str) -> Any:
    """The session log at ``path``, its state said on stderr when it is not complete;
    RecordingError (exit 2) when nothing in it could be read."""
    from app.errors import RecordingError
    from app.recording.reader import read_log

    log_ = read_log(path)
    if not log_.read_stats.messages:
        raise RecordingError(f"{path}: nothing readable: {log_.describe()}")
    if not log_.complete:
        print(f"warning: {path} is {log_.describe()}", file=sys.stderr)
    return log_


def cmd_export(args: argparse.Namespace) -> int:
    from app.recording.export import export_log

    paths = export_log(_open_log(args.file), Path(args.csv))
    for p in paths:
        print(p)
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from app.analysis.report import write_report
    from app.experiments.landing_report import is_result, render

    paths = [Path(p) for p in args.files]
    if len(paths) == 1 and is_result(paths[0]):
        print(render(paths[0], Path(args.out) if args.out else None))
        return 0
    if not args.out:
        raise EmulatorError("mgemu report: --out DIR is needed for session logs")
    print(write_report([_open_log(str(p)) for p in paths], Path(args.out)))
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from app.recording.reader import read_log
    from app.recording.recover import recover

    found = recover(Path(args.file), Path(args.out))
    print(f"{args.file}: {found.describe()}")
    print(f"wrote {args.out}: {read_log(args.out).describe()} (indexed copy)")
    return 0


def _space(args: argparse.Namespace, extra: list[Any] | None = None) -> Any:
    """The search space of --vary / --space / --method / --samples / --seed."""
    from app.experiments.search_space import load_space, make_space, parse_vary

    axes = [parse_vary(v) for v in args.vary] + list(extra or [])
    if args.space:
        base = load_space(Path(args.space))
        axes = list(base.axes) + axes
        return make_space(
            axes,
            args.method or base.method,
            args.samples or base.samples,
            base.seed if args.seed is None else args.seed,
            base.fixed,
        )
    return make_space(axes, args.method or "lhs", args.samples or 512, args.seed or 0)


def cmd_sweep(args: argparse.Namespace) -> int:
    from app.experiments.commands import sweep_main

    if args.vary or args.space or args.engine:
        from app.experiments.multi_sweep import space_sweep_main
        from app.experiments.search_space import Axis, parse_vary

        if args.compare:
            raise EmulatorError(
                "mgemu sweep: --compare goes with --key/--values on the local engine; "
                "with --vary or --engine, vary the second key too (--vary KEY=V1,V2)"
            )
        extra: list[Axis] = []
        if args.key:
            if not args.values:
                raise EmulatorError("mgemu sweep: --key needs --values")
            extra.append(parse_vary(f"{args.key}={args.values}"))
        if not args.vary and not args.space and not extra:
            raise EmulatorError("mgemu sweep: give --key/--values, --vary or --space")
        space_sweep_main(
            args.experiment,
            _space(args, extra),
            overrides=args.set,
            engine=args.engine or "local",
            processes=args.processes,
            address=args.address,
            timeout_s=args.timeout,
            out_dir=Path(args.out) if args.out else None,
            progress=not args.quiet,
        )
        return 0
    if not args.key or not args.values:
        raise EmulatorError("mgemu sweep: give --key and --values (or --vary KEY=LO:HI[:N])")
    sweep_main(
        args.experiment,
        args.key,
        args.values.split(","),
        overrides=args.set,
        processes=args.processes,
        out_dir=Path(args.out) if args.out else None,
        compare=args.compare,
    )
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    from app.experiments.calibration import calibrate_payload

    cfg = config_mod.load(None, args.set)
    run = calibrate_payload(cfg, args.poses, args.tilt, progress=_progress_bar("calibrate"))
    cal, p = run.calibration, run.calibration.payload
    print(f"payload mass      {p.mass_kg:.4f} kg   (robot model: {run.model_mass_kg:.4f} kg)")
    print(
        f"payload CoM in S  {np.round(p.com_S, 5).tolist()} m   "
        f"(robot model: {np.round(run.model_com_S, 5).tolist()} m)"
    )
    print(f"sensor bias       {np.round(p.bias_S, 5).tolist()} N, N m")
    print(
        f"residuals         {cal.residual_force_rms_N:.4g} N rms, "
        f"{cal.residual_torque_rms_Nm:.4g} N m rms over {cal.n_poses} poses"
    )
    print("config lines:")
    print(f"  controller.compensation.payload_mass_kg: {p.mass_kg:.5g}")
    print(f"  controller.compensation.payload_com_S_m: {np.round(p.com_S, 6).tolist()}")
    return 0


def cmd_find_landing(args: argparse.Namespace) -> int:
    from app.experiments.find_landing import Settings, find_landing, summary_text
    from app.experiments.landing_candidates import default_space

    cfg = config_mod.load(args.experiment, args.set)
    space = _space(args)
    space = default_space(
        cfg,
        space.axes,
        method=space.method,
        samples=space.samples,
        seed=space.seed,
        fixed=space.fixed,
    )
    settings = Settings(
        rest_limit_s=args.rest_limit, confirm=args.confirm, timeout_s=args.timeout or 600.0
    )
    out = Path(args.out)
    result = find_landing(
        cfg,
        space,
        out,
        settings,
        args.engine or "local",
        args.processes,
        args.address,
        progress=not args.quiet,
    )
    print(summary_text(result, out))
    return 0


def _engine_args(sp: argparse.ArgumentParser) -> None:
    sp.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="KEY=LO:HI[:N]",
        help="a range (N grid points) or KEY=A,B,C values; repeat for more keys",
    )
    sp.add_argument("--space", metavar="FILE.yaml", help="search space file (method, vary, ...)")
    sp.add_argument("--method", choices=["lhs", "grid"], help="Latin hypercube (default) or grid")
    sp.add_argument("--samples", type=int, help="Latin hypercube points in all (default 512)")
    sp.add_argument("--seed", type=int, help="Latin hypercube seed (default 0)")
    sp.add_argument("--engine", choices=["local", "ray"], help="local worker processes or Ray")
    sp.add_argument("--address", help="Ray cluster address (with --engine ray)")
    sp.add_argument("--timeout", type=float, help="time limit of one run [s]")
    sp.add_argument("--quiet", action="store_true", help="no progress bar")


def cmd_serve(args: argparse.Namespace) -> int:
    from app.ui.serve import serve

    values: dict[str, Any] = {}  # typed values, not YAML: --host :: or 127.1 stay strings
    if args.rig:
        values["rig"] = args.rig
    if args.host:
        values["console.host"] = args.host
    if args.port is not None:
        values["console.port"] = args.port
    cfg = config_mod.load(args.experiment, args.set, values=values)
    port = None
    if args.foxglove or args.foxglove_port is not None:
        port = DEFAULT_FOXGLOVE_PORT if args.foxglove_port is None else args.foxglove_port
        if not 0 <= port <= 65535:
            print(f"error: --foxglove-port must be 0..65535, got {port}", file=sys.stderr)
            return 2
    return serve(cfg, token=args.token, log_dir=Path(args.log_dir), foxglove_port=port)


def cmd_check_bridge(args: argparse.Namespace) -> int:
    """Check an arm bridge against docs/arm_bridge_protocol.md; exit 1 if a rule fails."""
    from app.hardware import conformance

    host, port = conformance.parse_address(args.address)
    if not args.json:
        print(
            f"checking the arm bridge at {host}:{port} (protocol v2); the arm moves joint 7 "
            "by well under 0.01 deg in all: keep the E-STOP within reach",
            flush=True,
        )
    operator = conformance.terminal_operator if args.estop else None
    results = conformance.check_bridge(host, port, operator=operator)
    if args.json:
        print(json.dumps([r._asdict() for r in results]))
    else:
        print(conformance.format_results(results))
    return 1 if any(r.outcome == "FAIL" for r in results) else 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mgemu", description=__doc__.split("\n\n")[0])
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    def with_set(sp: argparse.ArgumentParser) -> None:
        sp.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override a config value, e.g. controller.K=[0,0,0,0,0,0]",
        )

    r = sub.add_parser(
        "run",
        help="run an experiment headless and summarize it",
        description="Run an experiment headless and summarize it, emulation beside "
        "reference. Exit status: 0 done, 2 a bad config value or name, 3 the run faulted "
        "(the summary lists the faults; its metrics stop at the first).",
    )
    r.add_argument("experiment", help="preset name (see `mgemu list`) or a YAML file")
    with_set(r)
    r.add_argument("--out", help="session log path (.mcap); default runs/NAME-TIME.mcap")
    r.add_argument("--no-log", action="store_true", help="do not write a session log")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    s = sub.add_parser("serve", help="start the engine and the web console")
    s.add_argument("--experiment", default="astro_landing", help="initial experiment preset")
    with_set(s)
    s.add_argument("--host", help="bind address (default 127.0.0.1)")
    s.add_argument("--port", type=int, help="port (default 8080; 0 = any free port)")
    s.add_argument("--rig", choices=["sim", "kinematic", "fake-hardware", "hardware"])
    s.add_argument("--token", help="operator token (default: $MGEMU_TOKEN or random)")
    s.add_argument("--log-dir", default="runs", help="where session logs go")
    s.add_argument(
        "--foxglove",
        action="store_true",
        help="also stream the live session to the Foxglove app (WebSocket on the console's "
        f"host, port {DEFAULT_FOXGLOVE_PORT}; open ws://HOST:PORT in Foxglove)",
    )
    s.add_argument(
        "--foxglove-port",
        type=int,
        metavar="PORT",
        help=f"port of the Foxglove stream (implies --foxglove; default {DEFAULT_FOXGLOVE_PORT})",
    )
    s.set_defaults(func=cmd_serve)

    e = sub.add_parser("export", help="export a session log to CSV")
    e.add_argument("file")
    e.add_argument("--csv", required=True, metavar="DIR")
    e.set_defaults(func=cmd_export)

    rep = sub.add_parser("report", help="HTML + PNG report of one or more session logs")
    rep.add_argument("files", nargs="+", help="session logs, or one find-landing result DIR")
    rep.add_argument("--out", metavar="DIR", help="output directory (needed for logs)")
    rep.set_defaults(func=cmd_report)

    rec = sub.add_parser(
        "recover", help="write a valid, indexed copy of a cut or damaged session log"
    )
    rec.add_argument("file")
    rec.add_argument("--out", required=True, metavar="FILE.mcap")
    rec.set_defaults(func=cmd_recover)

    sw = sub.add_parser("sweep", help="run an experiment over values of config keys")
    sw.add_argument("experiment")
    sw.add_argument("--key", help="e.g. sensor.delay_s")
    sw.add_argument("--values", help="comma-separated YAML values")
    with_set(sw)
    sw.add_argument("--out", help="directory for the sweep table and plot")
    sw.add_argument("--processes", type=int, default=None, help="default: every core")
    sw.add_argument(
        "--compare",
        metavar="KEY=V1,V2",
        help="run the sweep once per value of a second key, e.g. "
        "controller.delay_compensation.mode=off,passivity",
    )
    _engine_args(sw)
    sw.set_defaults(func=cmd_sweep)

    fl = sub.add_parser(
        "find-landing",
        help="search approach, attitude, posture, surface and gravity for landings that stay",
    )
    fl.add_argument("experiment", help="preset name or YAML file (e.g. astro_landing)")
    with_set(fl)
    _engine_args(fl)
    fl.add_argument("--out", required=True, metavar="DIR", help="output directory")
    fl.add_argument("--processes", type=int, default=None, help="default: every core")
    fl.add_argument(
        "--rest-limit", type=float, default=3600.0, help="time to come to rest [s] (default 3600)"
    )
    fl.add_argument("--confirm", type=int, default=6, help="full-emulation runs (default 6)")
    fl.set_defaults(func=cmd_find_landing)

    cal = sub.add_parser(
        "calibrate",
        help="fit payload mass, CoM and sensor bias from static poses (simulated testbed)",
    )
    with_set(cal)
    cal.add_argument("--poses", type=int, default=9, help="number of static poses (>= 4)")
    cal.add_argument("--tilt", type=float, default=25.0, help="tilt of the poses [deg]")
    cal.set_defaults(func=cmd_calibrate)

    cb = sub.add_parser(
        "check-bridge",
        help="check an arm bridge against the protocol (docs/arm_bridge_protocol.md)",
    )
    cb.add_argument("address", metavar="HOST:PORT", help="the bridge's command port")
    cb.add_argument(
        "--estop", action="store_true", help="also check the E-STOP (an operator presses it)"
    )
    cb.add_argument("--json", action="store_true", help="print the results as JSON")
    cb.set_defaults(func=cmd_check_bridge)

    ls = sub.add_parser("list", help="list the experiment presets")
    ls.set_defaults(func=cmd_list)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except EmulatorError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
