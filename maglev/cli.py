"""``maglev-lab``: the command line of Maglev Lab.

    maglev-lab simulate --preset pabst-pid --set sampling.f0=4000 --duration 1 --output run.json
    maglev-lab design --preset pabst-pid --json
    maglev-lab presets
    maglev-lab identify run.csv --model static|electrical|arx|greybox [--preset P --set KEY=VALUE]
    maglev-lab labs check labs/        maglev-lab labs new my-worksheet
    maglev-lab serve [--host H] [--port P] [--labs DIR]

Bad input (an unknown preset or field, a non-finite or out-of-range value) is one line on stderr
that names the field and its allowed range; the exit status is 2 and nothing is written.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from importlib.metadata import entry_points
from pathlib import Path

from maglev import design_report
from maglev.config import ConfigError, check_duration, list_presets, load_config, parse_value, preset_data
from maglev.engine import signal_units, simulate
from maglev.jsonable import jsonable
from maglev.law import overrides as law_overrides

class UsageError(Exception):
    pass


def _overrides(pairs: list[str] | None) -> dict:
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise UsageError(f"--set {pair!r}: expected dotted.key=value (e.g. sampling.f0=4000)")
        key, value = pair.split("=", 1)
        try:
            out[key.strip()] = parse_value(value.strip())
        except ValueError as exc:  # too deep, too many digits: one line naming the field (exit 2)
            raise UsageError(f"--set {key.strip()}: {exc}") from None
    return out


def _load(args):
    if args.preset is None and args.config is None:
        raise UsageError("give --preset NAME or --config FILE (see 'maglev-lab presets')")
    overrides = _overrides(args.set)
    if getattr(args, "law", None):
        overrides.update(_law_overrides(args.law, args.law_output))
    return load_config(args.preset, config_file=args.config, overrides=overrides)


def _law_overrides(path: str, output: str | None) -> dict:
    """``--law FILE``: the file's law replaces the preset's digital controller (its output found from the text)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"--law {path}: cannot be read ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise UsageError(f"--law {path}: not UTF-8 text (byte {exc.start})") from None
    return law_overrides(text, output)  # a refused law: a ConfigError (exit 2, one line naming line and column)


def result_json(result) -> dict:
    """The JSON document of a run: config, signals (SI units), metrics, events."""
    return jsonable({
        "preset": result.config.name,
        "status": result.status,
        "units": _units(result),
        "signals": result.signals,
        "metrics": result.metrics,
        "events": result.events,
        "config": result.config.model_dump(mode="json"),
    })


def _units(result) -> dict[str, str]:
    units = signal_units(result.config)
    return {k: units.get(k, "") for k in result.signals}


def write_csv(result, fh) -> None:
    names = list(result.signals)
    w = csv.writer(fh)
    units = _units(result)
    w.writerow([f"{n} [{units[n]}]" if units.get(n) else n for n in names])
    cols = [result.signals[n] for n in names]
    for row in zip(*cols):
        w.writerow([f"{v:.10g}" for v in row])


def cmd_simulate(args) -> int:
    cfg = _load(args)
    out_path = Path(args.output) if args.output else None
    if out_path is not None and out_path.suffix.lower() not in (".json", ".csv"):
        raise UsageError(f"--output {args.output}: the file must end in .json or .csv")
    duration = args.duration if args.duration is not None else cfg.duration
    check_duration(duration, "--duration")  # before the run: named as the user wrote it
    result = simulate(cfg, duration=duration)
    if out_path is not None:
        tmp = out_path.with_name(out_path.name + ".part")
        with open(tmp, "w", newline="") as fh:
            if out_path.suffix.lower() == ".json":
                json.dump(result_json(result), fh)
            else:
                write_csv(result, fh)
        tmp.replace(out_path)
    m = result.metrics
    print(f"{cfg.name}: {duration:g} s simulated, status {result.status}")
    for key in ("P_ex", "P_ei", "P_fd", "P_ea"):
        print(f"  {key} = {m[key]:.5g}")
    print(f"  contacts {m['contacts']}, fell {m['fell']}, diverged {m['diverged']}"
          + (f" at t = {m['t_diverged']:.4g} s" if m["diverged"] else ""))
    if any(e["kind"] == "law_not_finite" for e in result.events):
        print("  the control law's output was not a finite number (a division by zero? the square root or log"
              " of a negative number?): the run stopped there")
    if out_path is not None:
        print(f"  wrote {out_path}")
    return 0


def cmd_design(args) -> int:
    report = design_report(_load(args)).to_json()
    if args.json:
        print(json.dumps(jsonable(report), indent=2))
        return 0
    print(f"architecture: {report['architecture']}")
    for name, gains in report["gains"].items():
        print(f"  {name}: {_short(gains)}")
    for name, poles in report["poles"].items():
        print(f"  poles {name}: {_short(poles)}")
    print("paper check:")
    for e in report["paper_check"]:
        mark = "ok " if e["agrees"] else "DIFF"
        ratio = f", ours/paper {e['ratio']:.3g}" if e.get("ratio") is not None else ""
        print(f"  [{mark}] {e['quantity']}: paper {e['paper']} / ours {e['computed']:.6g} {e['unit']}{ratio}  ({e['where']})")
        if e["note"]:
            print(f"         {e['note']}")
    for p in report["problems"]:
        print(f"  problem: {p}")
    return 0


def _short(value):
    """Numbers to 6 significant digits, complex poles as a+bj, for the text report."""
    if isinstance(value, dict) and set(value) == {"re", "im"}:
        re_, im = value["re"], value["im"]
        return f"{re_:.6g}" if im == 0 else f"{re_:.6g}{im:+.6g}j"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_short(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(str(_short(v)) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    return value


def cmd_presets(args) -> int:
    for name in list_presets():
        print(f"{name:24s} {preset_data(name).get('title', '')}")
    return 0


def cmd_labs(args) -> int:
    from maglev.labs import labs_check, labs_new  # lazy: the worksheets' machinery (python-control) only for labs
    from maglev.labs.reference import reference_markdown

    if args.labs_command == "check":
        return labs_check(args.path)
    if args.labs_command == "reference":
        print(reference_markdown(), end="")
        return 0
    if args.folder and args.directory and args.folder != args.directory:
        print(f"labs new: two folders given ('{args.folder}' and --directory '{args.directory}'); give one",
              file=sys.stderr)
        return 2
    return labs_new(args.name, args.folder or args.directory or "labs")


#: the entry-point group through which another package (the service, ``app``) adds subcommands: each entry a
#: function taking the ``add_subparsers()`` action, adding its parser and ``set_defaults(func=...)``
COMMANDS_GROUP = "maglev_lab.commands"

#: the commands the ``web`` extra adds (``app.cli``): where none registers them, each says what to install
EXTRA_COMMANDS = {"serve": "serve the live lab", "lti": "the LTI 1.3 tool's keys (docs/lms.md)",
                  "backup": "copy the answers database, its key and the answer spool into a folder"}


def cmd_identify(args) -> int:
    """``identify RUN.csv --model static|electrical|arx|greybox``: a fit of maglev.sysid on a run's signals."""
    from maglev import sysid
    from maglev.config import load_config

    try:
        data = sysid.read_csv(args.run)
    except sysid.SysidError as exc:
        raise UsageError(f"identify {args.run}: {exc}") from None
    cfg = load_config(args.preset, config_file=args.config, overrides=_overrides(args.set))
    need = {"static": ("t", "x", "i", "x_ref"), "electrical": ("t", "v", "i"), "arx": ("t", args.output, args.input),
            "greybox": ("t", "x", "i")}[args.model]
    missing = [c for c in need if c not in data]
    if missing:
        raise UsageError(f"identify {args.run}: --model {args.model} needs the column '{missing[0]}'"
                         f" (the file has: {', '.join(data)})")
    try:
        report = _identify(args, cfg, data, sysid)
    except sysid.SysidError as exc:
        raise UsageError(f"identify {args.run}: {exc}") from None
    if args.json:
        print(json.dumps(jsonable(report), indent=2))
    else:
        for key, value in report.items():
            print(f"{key} = {_short(value)}")
    return 0


def _identify(args, cfg, data, sysid) -> dict:
    """The report of one ``identify`` model: numbers and their intervals, SI units."""
    import numpy as np

    from maglev.config import with_overrides
    from maglev.plant import PabstParams

    if cfg.architecture != "cascade":
        raise sysid.SysidError(f"the fits are of the Pabst plant (the cascade); got architecture '{cfg.architecture}'")
    p = PabstParams.from_config(cfg.plant)
    if args.model == "static":
        x0, i0 = sysid.staircase_equilibria(data["t"], data["x"], data["i"], data["x_ref"])
        f = sysid.static_fit(x0, i0, m=p.m, g=p.g, f_e=p.f_e)
        return {"model": "static: i0 = sqrt((m g - f_e)/k) (x0 + delta)", "k": f.k, "k_ci95": list(f.k_ci),
                "delta": f.delta, "delta_ci95": list(f.delta_ci), "r2": f.r2, "equilibria": f.n,
                "x0": x0.tolist(), "i0": i0.tolist(), "units": "k N m^2/A^2, delta m, x0 m, i0 A"}
    if args.model == "electrical":
        x_h = cfg.excitation.held_x
        f = sysid.electrical_fit(data["t"], data["v"], data["i"], x_held=x_h, k=p.k)
        return {"model": "electrical: L di/dt = v - R i (sphere held)", "R": f.R, "R_ci95": list(f.R_ci), "L": f.L,
                "L_ci95": list(f.L_ci), "tau": f.tau, "held_x": x_h, "L1": f.L1, "nrmse": f.nrmse,
                "units": "R ohm, L and L1 = L - 2 k / held_x H (k of the configuration), tau s, held_x m"}
    if args.model == "arx":
        g = sysid.on_controller_grid(data, cfg.sampling.f0)
        y, u = g[args.output], g[args.input]
        T = cfg.sampling.T0
        f = sysid.arx_fit(y - y.mean(), u - u.mean(), args.na, args.nb, args.nk, T)
        z = f.poles()
        s_poles = np.log(z.astype(complex)) / T
        return {"model": f"arx({args.na},{args.nb},{args.nk}): A(q) {args.output} = B(q) {args.input} + e, T0 = {T:g} s",
                "a": f.a.tolist(), "b": f.b.tolist(), "one-step NRMSE": f.nrmse, "fit_percent": f.fit_percent,
                "poles_z": [{"re": float(c.real), "im": float(c.imag)} for c in z],
                "poles_s": [{"re": float(c.real), "im": float(c.imag)} for c in s_poles],
                "warning": "closed-loop data: least squares is biased by the fed-back noise (see maglev.sysid.arx_fit)"}
    pinned = with_overrides(cfg, sysid.controller_overrides(cfg))
    f = sysid.greybox_fit(pinned, data, t_from=args.t_from)
    x_e = float(np.mean(np.asarray(data["x"])[np.asarray(data["t"]) >= args.t_from])) + f.params.get("delta", 0.0)
    fitted = PabstParams(**{**p.__dict__, "k": f.params.get("k", p.k), "L1": f.params.get("L1", p.L1)})
    report = {"model": "greybox: eqs. 57-59 in closed loop with the configuration's controller (simulation error)",
              "params": f.params, "ci95": {k: list(v) for k, v in f.ci.items()}, "nrmse": f.nrmse, "runs": f.nfev,
              "x_e": x_e, "unstable_pole": float(np.max(sysid.linearized_poles(fitted, x_e).real)),
              "pole_theory": fitted.open_loop_pole(x_e), "units": "k N m^2/A^2, L1 H, delta m, x_e m, poles 1/s"}
    if args.validate:
        fresh = sysid.read_csv(args.validate)
        missing = [c for c in ("t", "x", "i", "v") if c not in fresh]
        if missing:
            raise sysid.SysidError(f"--validate {args.validate}: no column '{missing[0]}'")
        vcfg = with_overrides(pinned, _overrides(args.validate_set))
        val = sysid.validate(vcfg, fresh, f.params, t_from=args.t_from)
        report["validation"] = {
            "fit_percent": val.fit_percent, "nrmse": val.nrmse, "x_e": val.x_e,
            "unstable_pole": val.pole_identified, "pole_theory": val.pole_theory,
            "r_ee_outside": {y: w.outside_ee for y, w in val.whiteness.items()},
            "r_eu_outside": {y: w.outside_eu for y, w in val.whiteness.items()},
            "band": next(iter(val.whiteness.values())).band}
    return report


#: the top-level modules of pyproject.toml's "web" extra
_WEB_PACKAGES = {"fastapi", "starlette", "uvicorn", "viser", "websockets", "sqlalchemy", "latex2mathml", "markdown_it",
                 "pydantic_settings", "fastapi_offline"}


def _not_installed(args) -> int:
    print(f"{args.command}: the live lab needs the service's packages (its commands are not installed): "
          "pip install 'maglev-lab[web]'", file=sys.stderr)
    return 2


def add_plugin_commands(sub) -> None:
    """The subcommands registered in :data:`COMMANDS_GROUP` (by name), then a one-line stand-in for each of
    :data:`EXTRA_COMMANDS` that none registered. An entry that fails to load is reported on stderr and left
    out: the core's own commands still run."""
    added = set()
    for ep in sorted(entry_points(group=COMMANDS_GROUP), key=lambda e: e.name):
        if ep.name in added or ep.name in sub.choices:
            continue
        try:
            ep.load()(sub)
        except Exception as exc:  # a broken plugin: named, and the rest of the CLI still works
            print(f"maglev-lab: the command '{ep.name}' ({ep.value}) could not be added: {exc}", file=sys.stderr)
            continue
        added.add(ep.name)
    for name, help_ in EXTRA_COMMANDS.items():
        if name not in sub.choices:
            sub.add_parser(name, help=f"{help_} (needs maglev-lab[web])", add_help=False).set_defaults(
                func=_not_installed)  # its options, whatever they are, are let through (main)


def build_parser(extra=()) -> argparse.ArgumentParser:
    """The CLI's parser; ``extra``: functions adding subcommands (a package's own, where no installed metadata
    names its entry points: the image runs from its source, ``python -m app.cli``)."""
    ap = argparse.ArgumentParser(prog="maglev-lab", description="Maglev Lab: digital control of magnetic levitation")
    sub = ap.add_subparsers(dest="command", required=True)

    def config_args(p):
        p.add_argument("--preset", help="a shipped preset (see 'maglev-lab presets')")
        p.add_argument("--config", help="a TOML or JSON configuration file (merged over the preset)")
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a field by dotted path")

    p = sub.add_parser("simulate", help="run a simulation and print its metrics")
    config_args(p)
    p.add_argument("--duration", type=float, help="simulated seconds (default: the preset's)")
    p.add_argument("--output", help="write signals and metrics to FILE.json or FILE.csv")
    p.add_argument("--law", metavar="FILE", help="a control law (see docs/control-law.md) replacing the preset's"
                                                 " digital controller")
    p.add_argument("--law-output", choices=("v", "u"), help="what the law sets (default: v if it sets v, else u)")
    p.set_defaults(func=cmd_simulate)

    p = sub.add_parser("design", help="gains, closed-loop poles and the paper check")
    config_args(p)
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("presets", help="list the shipped presets")
    p.set_defaults(func=cmd_presets)

    p = sub.add_parser("identify", help="fit the plant to a run's CSV: static law, R and L, ARX, grey-box"
                                        " (docs/identification.md)")
    p.add_argument("run", help="a CSV the lab wrote (simulate --output run.csv, or the live lab's export)")
    p.add_argument("--model", required=True, choices=("static", "electrical", "arx", "greybox"),
                   help="static: k, delta from a staircase; electrical: R, L with the sphere held; arx: a linear"
                        " model of the closed-loop data; greybox: k, L1, delta through our engine and the controller")
    config_args(p)
    p.add_argument("--na", type=int, default=3, help="arx: order of A")
    p.add_argument("--nb", type=int, default=3, help="arx: order of B")
    p.add_argument("--nk", type=int, default=1, help="arx: input delay [samples]")
    p.add_argument("--input", default="v", help="arx: the input column (default v)")
    p.add_argument("--output", default="x", help="arx: the output column (default x)")
    p.add_argument("--t-from", type=float, default=0.1, help="greybox: leave out the samples before this time [s]")
    p.add_argument("--validate", metavar="FRESH.csv", help="greybox: validate the fit on a fresh run (another setpoint:"
                                                           " what differs, --validate-set)")
    p.add_argument("--validate-set", action="append", metavar="KEY=VALUE",
                   help="greybox: a setting of the fresh run that differs (e.g. reference.mean=0.015)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_identify)

    p = sub.add_parser("labs", help="lab worksheets: check a folder, scaffold a new one")
    labs = p.add_subparsers(dest="labs_command", required=True)
    q = labs.add_parser("check", help="validate every worksheet of a folder (schema, presets, controls, answers)",
                        description="Validate worksheets: one line per problem, file:line: ..., in Portuguese with the"
                                    " English in brackets on a Portuguese worksheet; 'aviso:'/'note:' lines warn"
                                    " without failing. Exit status 0 all pass, 1 problems, 2 no worksheet found."
                                    " / Confere os roteiros: uma linha por problema, com arquivo e linha.")
    q.add_argument("path", nargs="?", default="labs",
                   help="a folder of worksheets (every *.md in it) or one worksheet file (default: labs)"
                        " / a pasta de roteiros ou um arquivo de roteiro")
    q = labs.add_parser("new", help="scaffold a worksheet that passes check")
    q.add_argument("name", help="the worksheet's id and file name, e.g. meu-roteiro")
    q.add_argument("folder", nargs="?", default=None, help="the folder to write it in (default: labs)")
    q.add_argument("--directory", default=None, help="the same folder, as an option")
    q = labs.add_parser("reference", help="print the reference lists of docs/authoring.md (readouts,"
                                          " computations, controls per preset) as Markdown")
    p.set_defaults(func=cmd_labs)

    for add in extra:
        add(sub)
    add_plugin_commands(sub)
    return ap


def main(argv: list[str] | None = None, extra=()) -> int:
    ap = build_parser(extra)
    args, unknown = ap.parse_known_args(argv)
    if unknown and args.func is not _not_installed:  # what parse_args says; a stand-in takes any options
        ap.error(f"unrecognized arguments: {' '.join(unknown)}")
    try:
        return args.func(args)
    except (ConfigError, UsageError) as exc:
        print(f"maglev-lab: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
