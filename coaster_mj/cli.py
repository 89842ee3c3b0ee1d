"""The ``coaster-mj`` command: a thin typer layer, one sub-command (group) per stage (SPEC §1).

Every command is a call into the library; the stage modules' ``commands.py`` hold the typer
wrappers. Bad input raises :class:`coaster_mj.errors.CoasterError`; here it becomes one line
on stderr and exit status 2, with the traceback only under ``--debug``.
"""

from __future__ import annotations

import sys

import typer

try:  # typer >= 0.22 vendors click; its exceptions are the ones the app raises
    from typer._click import exceptions as click_exc
except ImportError:  # older typer runs on the click package
    from click import exceptions as click_exc

from coaster_mj import __version__

# the stages' commands modules: each imports its library inside the command (marked `# lazy:`),
# so that `coaster-mj --help` stays fast
from coaster_mj.accel import commands as accel_cmd
from coaster_mj.errors import CoasterError
from coaster_mj.fem import commands as fem_cmd
from coaster_mj.loads import commands as loads_cmd
from coaster_mj.pipeline import commands as pipeline_cmd
from coaster_mj.sim import commands as sim_cmd
from coaster_mj.track import commands as track_cmd
from coaster_mj.vehicle import commands as vehicle_cmd
from coaster_mj.viz import commands as viz_cmd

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


def _register() -> None:
    app.add_typer(track_cmd.app, name="track", help="Track layer: NoLimits 2 CSV, rails, splines, sections, layout builder.")
    app.add_typer(vehicle_cmd.app, name="model", help="Vehicle definition and generated MJCF model.")
    app.command("simulate", help="Ride simulation in MuJoCo for the occupancy configurations.")(sim_cmd.simulate)
    app.command("accel", help="Passenger accelerations against EN 13814 (time-duration limits).")(accel_cmd.accel)
    app.command("loadcases", help="Joint-load validation, sampling, conventional and optimized loadcases.")(loads_cmd.loadcases)
    app.add_typer(fem_cmd.app, name="fem", help="Chassis-beam finite elements: static, modal, transient, fatigue.")
    app.command("sweep", help="Operating-case sweep on Dask: every case's ride, EN 13814 and loads; envelopes.")(
        pipeline_cmd.sweep)
    app.command("pipeline", help="The whole analysis on the shipped defaults, one report and one replay.")(pipeline_cmd.pipeline)
    app.command("replay", help="Write or open a rerun recording of a ride or a pipeline run.")(viz_cmd.replay)


_register()


def _plain_help(t: typer.Typer) -> None:
    """Plain (non-rich) help for every sub-app: the stage modules build their own Typer."""
    t.rich_markup_mode = None
    for g in t.registered_groups:
        if g.typer_instance is not None:
            _plain_help(g.typer_instance)


_plain_help(app)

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


def command():
    """The click command of the app with consistent metavars (built per call: commands may be
    registered after import)."""
    from typer import core

    cmd = typer.main.get_command(app)
    _metavars(cmd, core._click.Context(cmd))
    return cmd


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the CLI, turning bad input into one clear line and exit status 2."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    try:
        # Under standalone_mode=False click returns the exit code of typer.Exit(code).
        rc = command()(args=args, prog_name="coaster-mj", standalone_mode=False)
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
    return rc if isinstance(rc, int) else 0


if __name__ == "__main__":
    sys.exit(main())
