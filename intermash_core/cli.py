"""The ``intermash`` command line: thin parsing and dispatch; the core's only module that prints, and where
errors become exit codes (plugins' command handlers print their own commands' output; docs/architecture.md,
"Printing and exiting").

Exit codes: 0 ok, 2 usage or config error, 1 failure.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence

from .errors import IntermashError, UsageError

__all__ = ["main", "run_command", "build_parser", "console", "command_group", "key_values", "add_ik_option"]


def console():
    """The shared rich console (stdout)."""
    from rich.console import Console

    return Console(highlight=False, soft_wrap=True)


def progress_bar(transient: bool = False, remaining: bool = False):
    """The commands' progress display (rich): a task's description, a bar, done / total and the elapsed time (or,
    with ``remaining``, the estimated time left); ``transient`` clears it when done."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    clock = TimeRemainingColumn() if remaining else TimeElapsedColumn()
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        clock,
        console=console(),
        transient=transient,
    )


def command_group(subparsers, name: str, help: str = ""):
    """Return the sub-command action of command group ``name`` (``intermash NAME ...``), creating it if needed.

    Several plugins can add subcommands to one group (``intermash hand add`` and ``intermash hand patches``
    come from different plugins) whatever order their ``register_commands`` hooks run in.
    """
    if name in subparsers.choices:
        parser = subparsers.choices[name]
        if getattr(parser, "_intermash_group", None) is None:
            raise UsageError(f"command {name!r} is not a command group")
        if help and not getattr(parser, "_intermash_help_set", False):
            parser.description = help
        return parser._intermash_group
    parser = subparsers.add_parser(name, help=help, description=help)
    group = parser.add_subparsers(dest=f"{name}_command", metavar="SUBCOMMAND", parser_class=_Parser)
    parser._intermash_group = group
    parser._intermash_help_set = bool(help)
    parser.set_defaults(func=lambda args, _p=parser: (_p.print_help(), 2)[1])
    return group


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse exits 2 on usage errors; keep that, with our prefix
        self.print_usage(sys.stderr)
        self.exit(2, f"intermash: error: {message}\n")


def _cmd_plugins(args) -> int:
    from .registry import KINDS, get_registry

    reg = get_registry()
    data = {}
    for kind in KINDS:
        data[kind] = [
            {"name": c.name, "plugin": c.plugin, "distribution": c.distribution, "description": c.description}
            for c in sorted(reg.components(kind).values(), key=lambda c: c.name)
        ]
    if args.json:
        print(json.dumps(data, indent=2))
        return 0
    from rich.table import Table

    con = console()
    for kind, rows in data.items():
        t = Table(title=kind, title_justify="left", show_edge=False)
        for col in ("name", "plugin", "distribution", "description"):
            t.add_column(col)
        for r in rows:
            t.add_row(r["name"], r["plugin"], r["distribution"], r["description"])
        if not rows:
            t.add_row("(none)", "", "", "")
        con.print(t)
        con.print()
    return 0


def _cmd_config_show(args) -> int:
    from .config import to_yaml
    from .registry import get_registry

    comp = get_registry().get(args.kind, args.name)
    if comp.config is None:
        print(f"# {args.kind} {args.name!r} takes no options")
        return 0
    print(f"# {args.kind} {comp.name!r} defaults ({comp.config.__name__}, from plugin {comp.plugin})")
    print(to_yaml(comp.config), end="")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Build the parser, including every plugin's ``register_commands`` subcommands."""
    from .plugins import get_plugin_manager

    parser = _Parser(prog="intermash", description="Cross-embodiment dexterous grasp synthesis.")
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    p = sub.add_parser(
        "plugins", help="list every registered component by kind, with its plugin and distribution"
    )
    p.add_argument("--json", action="store_true", help="print JSON keyed by kind")
    p.set_defaults(func=_cmd_plugins)

    p = sub.add_parser("config", help="inspect component configs")
    csub = p.add_subparsers(dest="config_command", metavar="SUBCOMMAND", parser_class=_Parser)
    ps = csub.add_parser("show", help="print a component's default config as YAML")
    from .registry import KINDS

    ps.add_argument("kind", choices=sorted(KINDS), help="component kind")
    ps.add_argument("name", help="registered component name")
    ps.set_defaults(func=_cmd_config_show)

    get_plugin_manager().hook.register_commands(subparsers=sub)
    return parser


def key_values(items: Sequence[str], flag: str) -> dict:
    """``["a=1", "b=x"]`` (a repeatable ``FLAG KEY=VALUE`` option) -> ``{"a": 1, "b": "x"}``, values read as YAML.

    Raises :class:`UsageError` naming ``flag`` and the item for one without ``=`` or a key.
    """
    import yaml

    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise UsageError(f"{flag} {item!r}: give KEY=VALUE, e.g. {flag} penetration=0")
        out[key.strip()] = yaml.safe_load(value)
    return out


def add_fabric_options(parser, accelerator: str, device_option: str) -> None:
    """Declare ``--devices``, ``--num-nodes`` and ``--accelerator`` of a command that runs its work in several
    processes through Lightning Fabric (``intermash encode``, ``intermash data synth``).

    ``accelerator`` is the default of ``--accelerator``; ``device_option`` names the option one process
    computes on instead (its help says so: with one process ``--accelerator`` changes nothing).
    """
    parser.add_argument(
        "--devices", type=int, default=1, help="processes on this machine (Lightning Fabric DDP)"
    )
    parser.add_argument(
        "--num-nodes", type=int, default=1, help="machines (Lightning Fabric; see docs/data.md)"
    )
    parser.add_argument(
        "--accelerator",
        default=accelerator,
        choices=["cpu", "cuda", "gpu", "mps", "auto"],
        help="Fabric's, with --devices / --num-nodes > 1: each process computes on its own GPU when it gets one "
        f"(one process computes on {device_option}, e.g. device=cuda)",
    )


def add_ik_option(parser, note: str) -> None:
    """Declare the repeatable ``--ik KEY=VALUE`` option of a command that runs the patch IK solver.

    Each value is an option of the ``patch`` IK solver (``IKConfig``); the handler reads them with
    ``key_values(args.ik, "--ik")``. ``note`` ends the help (what the command does with them).
    """
    parser.add_argument(
        "--ik",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help=f"an option of the patch IK solver (repeatable), {note}",
    )


#: the names a command gives its trailing ``key=value`` positionals (``train CONFIG [overrides ...]``)
KEY_VALUE_POSITIONALS = ("overrides", "options")


def parse_arguments(parser, argv: Sequence[str]):
    """``parser.parse_args(argv)``, also taking ``key=value`` items placed after an option.

    argparse fills a command's ``[overrides ...]`` positional once, so in ``intermash train tiny --identity
    max_steps=5`` or ``intermash adapt HAND --out D lr=1e-4`` the items after the option were "unrecognized
    arguments". Left-over items that all look like ``key=value`` are appended, in order, to the command's
    ``overrides`` (or ``options``) list; anything else is the usual usage error.
    """
    args, rest = parser.parse_known_args(list(argv))
    if rest:
        field = next((f for f in KEY_VALUE_POSITIONALS if isinstance(getattr(args, f, None), list)), None)
        if field is None or not all("=" in a and not a.startswith("-") for a in rest):
            parser.error(f"unrecognized arguments: {' '.join(rest)}")
        getattr(args, field).extend(rest)
    return args


def run_command(argv: Sequence[str], quiet: bool = True) -> str:
    """Run an ``intermash`` command in this process (how pipelines compose commands, which are public).

    Errors propagate as the :class:`IntermashError` the command raised (not an exit code); a non-zero return
    code raises :class:`IntermashError`. Returns what the command printed to stdout (captured when ``quiet``).
    """
    import contextlib
    import io

    parser = build_parser()
    try:
        args = parse_arguments(parser, list(argv))
    except SystemExit as exc:  # argparse: a usage error
        raise UsageError(f"bad arguments for `intermash {' '.join(argv)}` (exit {exc.code})") from None
    func = getattr(args, "func", None)
    if func is None:
        raise UsageError(f"`intermash {' '.join(argv)}` names no command")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf) if quiet else contextlib.nullcontext():
        rc = func(args)
    if rc not in (None, 0):
        raise IntermashError(f"`intermash {' '.join(argv)}` failed with exit code {rc}")
    return buf.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``intermash`` console script; returns the exit code.

    Called as the console script (``argv`` None), a Ctrl-C that arrives after the command has returned is
    ignored: the interpreter's shutdown (which can take a second with SAPIEN and torch loaded) would otherwise
    die of SIGINT and report a finished run as interrupted.
    """
    console_script = argv is None
    if console_script:
        _interrupt_outside_imports()
    try:
        return _main(list(sys.argv[1:] if argv is None else argv))
    finally:
        if console_script:
            _ignore_sigint_from_now_on()


def _interrupt_outside_imports() -> None:
    """Raise Ctrl-C's ``KeyboardInterrupt`` only outside module imports; one during an import comes right after.

    A ``KeyboardInterrupt`` raised while a module is being imported can turn into something else: a C extension
    whose initialisation it interrupts reports ``ImportError: initialization failed``, and libraries that import
    optional parts under ``except ImportError`` then swallow it; the run goes on to the end as if Ctrl-C had never
    been pressed, or fails later with an unrelated error. So while the main thread is inside the import machinery
    the interrupt is re-sent to this process 50 ms later, until it lands outside an import.
    """
    import os
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return  # someone chose another handler (or SIG_IGN): keep it

    def handler(signum, frame):
        f = frame
        while f is not None:
            if f.f_code.co_filename.startswith("<frozen importlib"):
                t = threading.Timer(0.05, os.kill, (os.getpid(), signum))
                t.daemon = True
                t.start()
                return
            f = f.f_back
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, handler)


def _ignore_sigint_from_now_on() -> None:
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # kept through finalization (Python resets only its own)


def _main(argv: list[str]) -> int:
    try:
        parser = build_parser()
        args = parse_arguments(parser, argv)
        if args.version:
            from importlib.metadata import version

            print(version("intermash"))
            return 0
        func = getattr(args, "func", None)
        if func is None:
            parser.print_help()
            return 2
        rc = func(args)
        return 0 if rc is None else int(rc)
    except UsageError as exc:
        print(f"intermash: error: {exc}", file=sys.stderr)
        return 2
    except IntermashError as exc:
        print(f"intermash: failed: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("intermash: interrupted (finished work is kept; rerun to resume)", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader of stdout went away (`intermash ... | head`): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no second error when Python flushes
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
