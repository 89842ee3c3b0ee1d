"""The ``coaster-mj`` command: a thin typer layer, one sub-command (group) per stage (docs/architecture.md).

Every command is a call into the library; the stage modules' ``commands.py`` hold the typer
wrappers. Bad input raises :class:`coaster_mj.errors.CoasterError`; here it becomes one line
on stderr and exit status 2, with the traceback only under ``--debug``.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import sys
from pathlib import Path

import typer

try:  # typer >= 0.22 vendors click; its exceptions are the ones the app raises
    from typer._click import exceptions as click_exc
except ImportError:  # older typer runs on the click package
    from click import exceptions as click_exc

from coaster_mj import __version__
from coaster_mj.errors import CoasterError, Terminated, raise_on_sigterm, sigterm_received

app = typer.Typer(
    name="coaster-mj",
    help="Dynamic loads of spinning roller-coaster cars: NoLimits 2 track -> MuJoCo ride -> "
    "EN 13814 -> loadcases -> scikit-fem beam analysis -> fatigue -> report.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    # plain click help: rich markup would swallow every bracketed word of the help texts
    # ("[m]", "[beam_section]", "(default: [...])")
    rich_markup_mode=None,
    add_completion=True,
)

_state = {"debug": False}


def _version(value: bool) -> None:
    if value:
        typer.echo(f"coaster-mj {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    debug: bool = typer.Option(False, "--debug", help="Show full tracebacks on errors."),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="Print the version and exit."),
) -> None:
    _state["debug"] = debug


# Every command: (name, its commands module, the typer app or function there, help). A
# command's module is imported when the command runs (or for the full help): a package's
# __init__ may load MuJoCo, scipy or matplotlib, and `coaster-mj pipeline` on an unchanged
# run should not pay for the other stages' imports.
COMMANDS = [
    ("track", "coaster_mj.track.commands", "app",
     "Track layer: NoLimits 2 CSV, rails, splines, sections, layout builder."),
    ("model", "coaster_mj.vehicle.commands", "app", "Vehicle definition and generated MJCF model."),
    ("simulate", "coaster_mj.sim.commands", "simulate", "Ride simulation in MuJoCo for the occupancy configurations."),
    ("accel", "coaster_mj.accel.commands", "accel", "Passenger accelerations against EN 13814 (time-duration limits)."),
    ("loadcases", "coaster_mj.loads.commands", "loadcases",
     "Joint-load validation, sampling, conventional and optimized loadcases."),
    ("fem", "coaster_mj.fem.commands", "app", "Chassis-beam finite elements: static, modal, transient, fatigue."),
    ("sweep", "coaster_mj.pipeline.commands", "sweep",
     "Operating-case sweep on Dask: every case's ride, EN 13814 and loads; envelopes."),
    ("pipeline", "coaster_mj.pipeline.commands", "pipeline",
     "The whole analysis on the shipped defaults, one report and one replay."),
    ("replay", "coaster_mj.viz.commands", "replay", "Write or open a rerun recording of a ride or a pipeline run."),
    ("diff", __name__, "diff", "Compare two result directories: every summary.json value and parquet column."),
]
_ORDER = {name: k for k, (name, *_) in enumerate(COMMANDS)}


def diff(
    a: Path = typer.Argument(..., metavar="A", help="Reference: a ride, stage or pipeline results directory (or one file)."),
    b: Path = typer.Argument(..., metavar="B", help="The results compared with A (same layout)."),
    rtol: float = typer.Option(1e-9, "--rtol", help="Largest relative difference accepted (exit status 1 above it)."),
    show: int = typer.Option(10, "--show", help="Differences listed, largest first."),
) -> None:
    """Every summary.json value and every parquet column of A against B (coaster_mj.diff)."""
    from coaster_mj.diff import diff_dirs  # lazy: CLI start-up time

    res = diff_dirs(a, b)
    big = sorted(res.differences, key=lambda d: d.value, reverse=True)
    typer.echo(f"{res.files} files, {res.values} values compared; {len(big)} differ")
    for d in big[:show]:
        typer.echo(f"  {d.line()}")
    if len(big) > show:
        typer.echo(f"  ... {len(big) - show} more")
    top = res.largest
    where = f" in {top.where}" if top is not None else ""
    typer.echo(f"largest difference {top.value if top else 0:.3g}{where} (limit {rtol:g})")
    if res.exceeds(rtol):
        raise typer.Exit(1)
_registered: set[str] = set()


def _register(names: set[str] | None = None) -> None:
    """Add the commands ``names`` (None: all) to the app, each once, in the order of COMMANDS."""
    for name, module, attr, text in COMMANDS:
        if name in _registered or (names is not None and name not in names):
            continue
        obj = getattr(importlib.import_module(module), attr)  # lazy: start-up time, see COMMANDS
        if isinstance(obj, typer.Typer):
            _plain_help(obj)
            app.add_typer(obj, name=name, help=text)
        else:
            app.command(name, help=text)(obj)
        _registered.add(name)
    app.registered_groups.sort(key=lambda g: _ORDER.get(g.name, len(_ORDER)))
    app.registered_commands.sort(key=lambda c: _ORDER.get(c.name, len(_ORDER)))


def _plain_help(t: typer.Typer) -> None:
    """Plain (non-rich) help for every sub-app: the stage modules build their own Typer."""
    t.rich_markup_mode = None
    for g in t.registered_groups:
        if g.typer_instance is not None:
            _plain_help(g.typer_instance)


_plain_help(app)


def _invoked(args: list[str]) -> set[str] | None:
    """The command a command line runs (its first word), or None (--help, completion, unknown:
    every command is needed)."""
    first = next((a for a in args if not a.startswith("-")), None)
    return {first} if first in _ORDER and "--help" not in args[:args.index(first)] else None


# One metavar style for every option that does not name its own (DIR, TOML, ...): click's
# upper-case type names, a list option shown by its item type (it is repeated).
_METAVAR = {"path": "PATH", "float": "FLOAT", "int": "INT", "str": "TEXT", "bool": "BOOL"}


def _metavars(cmd, ctx) -> None:
    from typer import core

    for param in cmd.params:
        if param.param_type_name == "argument":
            # an argument is shown by its name (RUN_DIR); typer appends "<list[Path]>" to it
            param.display_type_rich = lambda ctx=None: None
            continue
        if param.metavar is not None or getattr(param, "is_flag", False) or not hasattr(param, "display_type"):
            continue
        label = param.display_type(ctx).strip("<>")
        if label.startswith("list[") and label.endswith("]"):
            label = label[5:-1]
        param.metavar = _METAVAR.get(label.lower(), label.upper() if label.isidentifier() else label)
    for sub in getattr(cmd, "commands", {}).values():
        _metavars(sub, core._click.Context(sub, parent=ctx))


def command(names: set[str] | None = None):
    """The click command of the app with the commands ``names`` (None: all) and consistent
    metavars (built per call: commands may be registered after import)."""
    from typer import core

    _register(names)
    cmd = typer.main.get_command(app)
    _metavars(cmd, core._click.Context(cmd))
    return cmd


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning bad input into one clear line and exit status 2, and
    SIGTERM into an orderly stop (every ``finally`` runs: workers stopped, temporaries removed)
    with exit status 143."""
    args = list(sys.argv[1:] if argv is None else argv)
    raise_on_sigterm()              # (again: forgets a SIGTERM of an earlier in-process call)
    try:
        rc = _main(args)
    except Terminated:
        rc = 143
    if sigterm_received():
        typer.echo("terminated", err=True)
        return 143
    return rc


def _main(args: list[str]) -> int:
    debug = "--debug" in args
    try:
        # Under standalone_mode=False click returns the exit code of typer.Exit(code).
        rc = command(_invoked(args))(args=args, prog_name="coaster-mj", standalone_mode=False)
    except CoasterError as exc:
        if debug:
            raise
        typer.echo(f"error: {exc}", err=True)
        return 2
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        typer.echo("aborted", err=True)
        return 130
    except click_exc.ClickException as exc:
        exc.show()
        return exc.exit_code
    except Terminated:
        raise                       # main() reports it
    except KeyboardInterrupt:
        typer.echo("interrupted", err=True)
        return 130
    except OSError as exc:
        # a path the system refused (unwritable --out, a file where a directory is needed, a
        # full disk): the user's environment, not a bug, so one error line and exit status 2
        if debug or not exc.filename:
            if debug:
                raise
            typer.echo(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)", err=True)
            return 1
        typer.echo(f"error: {exc.filename}: {exc.strerror or exc}", err=True)
        return 2
    except Exception as exc:  # noqa: BLE001 - last resort: one line unless --debug
        if debug:
            raise
        typer.echo(f"internal error: {type(exc).__name__}: {exc} (rerun with --debug for the traceback)", err=True)
        return 1
    if rc == 130 and not sigterm_received():    # typer returns Ctrl-C (KeyboardInterrupt) as 130
        typer.echo("interrupted", err=True)
    return rc if isinstance(rc, int) else 0


def run() -> None:
    """The console script (``coaster-mj``, ``python -m coaster_mj.cli``): :func:`main`, then the
    process ends. An interrupted or terminated command (130, 143) ends at once once its cleanup
    has run (its workers stopped, its temporaries removed, in ``finally`` blocks): the
    interpreter's exit handlers (concurrent.futures joining its pools' manager threads, module
    teardown) add nothing but time to a stop the user asked for."""
    rc = main()
    if rc in (130, 143):
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        os._exit(rc)
    sys.exit(rc)


if __name__ == "__main__":
    run()
