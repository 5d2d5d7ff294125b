"""The ``granmix`` command line: a thin click layer over the library.

Every sub-command lives in its own module and is registered here.  Parameter
errors print one line naming the parameter and exit with status 2.
"""

from __future__ import annotations

import importlib
import os
import sys

import click

from granmix import __version__
from granmix.errors import NoSteadyStateError, ParameterError, WorkerError
from granmix._labels import RENAMED, RenamedWarning, cli_option, warn_renamed
from granmix._procs import Terminated, interrupt_on_signals

#: sub-command name -> "module:attribute"
COMMANDS = {
    "ratio": "granmix.cli._ratio:ratio",
    "reproduce": "granmix.cli._reproduce:reproduce",
    "sweep": "granmix.cli._sweep:sweep",
    "plot": "granmix.cli._plot:plot",
    "dsmc": "granmix.cli._dsmc:dsmc",
    "explore": "granmix.cli._explore:explore",
    "md": "granmix.cli._md:md",
}


#: options that take one value per species: ``--mass 1 3.6`` is read as ``--mass=1 3.6``
MULTI_VALUE_OPTIONS = tuple(cli_option(name) for name in ("mass", "diameter", "number_density")) \
    + ("--alpha", "--power")
#: former option -> option, accepted for one release with a note on stderr
RENAMED_OPTIONS = {cli_option(old): cli_option(new) for old, new in RENAMED.items()
                   if new == "number_density" and len(old) > 1}


def _current_option(tok: str) -> str:
    name, eq, value = tok.partition("=")
    if name in RENAMED_OPTIONS:
        warn_renamed(name, RENAMED_OPTIONS[name], "option", stacklevel=2)
        return RENAMED_OPTIONS[name] + eq + value
    return tok


def _is_option(tok: str) -> bool:
    """Whether a token after a per-species option starts the next option: ``--name``,
    or a short one (``-q``, ``-h``), not a negative value (``-1``, ``-inf``)."""
    if tok.startswith("--"):
        return True
    return (len(tok) > 1 and tok[0] == "-" and tok[1:].isalpha()
            and tok[1:].lower() not in ("inf", "infinity", "nan"))


def join_multi_values(args):
    """Gather the values after a per-species option up to the next option (and read a
    former option name as its new one)."""
    out, i = [], 0
    args = [_current_option(a) if a.startswith("--") else a for a in args]
    while i < len(args):
        tok = args[i]
        if tok in MULTI_VALUE_OPTIONS:
            values = []
            i += 1
            while i < len(args) and not _is_option(args[i]):
                values.append(args[i])
                i += 1
            out.append(f"{tok}={' '.join(values)}")
            continue
        out.append(tok)
        i += 1
    return out


class _LazyGroup(click.Group):
    def main(self, args=None, *posargs, **kwargs):
        if args is None:
            args = sys.argv[1:]
        return super().main(join_multi_values(args), *posargs, **kwargs)

    def list_commands(self, ctx):
        return sorted(COMMANDS)

    def get_command(self, ctx, name):
        target = COMMANDS.get(name)
        if target is None:
            return None
        module, attr = target.split(":")
        return getattr(importlib.import_module(module), attr)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="granmix")
def cli():
    """granmix: granular temperatures of inelastic hard-sphere mixtures."""


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    """Warnings on the command line: one line, ``warning: ...``."""
    try:
        (file or sys.stderr).write(f"warning: {message}\n")
    except OSError:
        pass


def _stdout_broken(exc: OSError) -> bool:
    """Whether ``exc`` came from writing the standard output (the commands write it
    with ``click.echo``; the error messages go to the standard error); if so the
    standard output is pointed at /dev/null, so that the exit's flush of what is
    left in its buffer does not fail again."""
    tb = exc.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    if tb is None or tb.tb_frame.f_code is not click.utils.echo.__code__:
        return False
    if tb.tb_frame.f_locals.get("file") not in (None, sys.stdout):
        return False
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    return True


def main(argv=None):
    """Console entry point: run the CLI, turning parameter errors into exit 2."""
    import signal
    import warnings

    warnings.showwarning = _one_line_warning
    warnings.simplefilter("default", RenamedWarning)
    interrupt_on_signals()
    try:
        cli.main(args=argv, prog_name="granmix", standalone_mode=False)
    except click.exceptions.Abort as exc:
        if isinstance(exc.__cause__, Terminated):
            click.echo("Terminated (SIGTERM).", err=True)
            sys.exit(128 + signal.SIGTERM)
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except click.UsageError as exc:
        # one line, naming the option; the usage text is a --help away (the command's)
        where = exc.ctx.command_path if exc.ctx is not None else "granmix"
        click.echo(f"Error: {exc.format_message()} (see '{where} --help')", err=True)
        sys.exit(2)
    except click.ClickException as exc:
        click.echo(f"Error: {exc.format_message()}", err=True)
        sys.exit(exc.exit_code)
    except WorkerError as exc:
        # a run that could not finish (a worker killed or crashed): exit status 1
        click.echo(f"Error: {exc}", err=True)
        sys.exit(1)
    except NoSteadyStateError as exc:
        # a point with no steady state: the reason, exit status 1 (as a failed result)
        click.echo(f"Error: {exc}", err=True)
        sys.exit(1)
    except ParameterError as exc:
        click.echo(f"Error: {exc}", err=True)
        sys.exit(2)
    except OSError as exc:
        # a file that cannot be read or written outside the checked paths, or the
        # standard output (a full disk, a closed pipe): one line
        if not getattr(exc, "filename", None) and _stdout_broken(exc):
            click.echo(f"Error: stdout: cannot write the standard output: "
                       f"{exc.strerror or exc}", err=True)
            sys.exit(2)
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        click.echo(f"Error: file{where}: {exc.strerror or exc}", err=True)
        sys.exit(2)
    except MemoryError:
        click.echo("Error: out of memory (use a smaller run)", err=True)
        sys.exit(2)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    sys.exit(0)
