"""``maglev-lab``: the command line of Maglev Lab.

    maglev-lab simulate --preset pabst-pid --set sampling.f0=4000 --duration 1 --output run.json
    maglev-lab design --preset pabst-pid --json
    maglev-lab presets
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


def build_parser() -> argparse.ArgumentParser:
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

    add_plugin_commands(sub)
    return ap


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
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
