"""Command-line interface: parses arguments and calls library functions, nothing more.

Exit codes: 0 success, 2 bad input (scenario, arguments), 1 a computation that failed
(no convergence, FMU fault); one message on stderr, never a traceback.
"""
from __future__ import annotations

import argparse
import logging
import signal
import sys
from pathlib import Path

from .errors import EXIT_BAD_INPUT, EXIT_FAILED

log = logging.getLogger("trainbridge")

LARGE_HELP = "run beyond the limits on steps, memory and PSD work (the limits: docs, Reliability)"
CONTACT_HELP = ("override [solver].contact: the wheels always on the rail (bilateral, the paper's) or free to leave "
                "it (unilateral)")
REDUCTION_HELP = "override [bridge].reduction: the full FE model (none) or its modes up to the Eurocode cutoff (modal)"


def _out_path(text: str) -> Path:
    """An ``--out`` argument: a non-empty path (``Path("")`` would be the current folder)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"got {text!r}, expected the path of an output folder or file")
    return Path(text)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors: same style, exit 2
        self.print_usage(sys.stderr)
        sys.stderr.write(f"trainbridge: error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


#: The shipped scenarios, for the help texts (``trainbridge study paper`` etc.).
SCENARIO_HELP = ("scenario TOML file, or the name of a shipped scenario: paper (the paper's bridge and train), "
                 "paper_study, paper_seeds, en1991_hslm")
OUT_FOLDER_HELP = "output folder (created; an existing one is replaced only if it holds a previous trainbridge output)"

#: One example per command, shown at the end of its help page.
EXAMPLES = {
    "modes": "example:\n  trainbridge modes paper --count 5",
    "export": "example:\n  trainbridge bridge export paper --out paper_bridge.json",
    "run": "examples:\n  trainbridge run paper --out run_paper\n"
           "  trainbridge run paper --method iterative --out run_fmu   # the FMUs and the iterating master",
    "compare": "example:\n  trainbridge compare paper --out cmp_paper   # coupled vs iterative vs explicit",
    "study": "examples:\n  trainbridge study paper --quick --out study_quick   # the paper's section 5, coarse grid\n"
             "  trainbridge study en1991_hslm --out en_check        # the EN 1991-2 dynamic check\n"
             "  trainbridge study paper --scheduler tcp://host:8786 --out study_dask",
    "bridge": "example:\n  trainbridge bridge export paper --out paper_bridge.json",
    "fmus": "example:\n  trainbridge fmus build paper --out fmus_paper",
    "build": "example:\n  trainbridge fmus build paper --out fmus_paper   # bridge and vehicle FMUs, system.ssp",
}


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("trainbridge")
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown (not installed)"


def _command(sub, name: str, help_text: str, example_key: str | None = None):
    """A subcommand whose help page ends with its example (kept as written, line by line)."""
    return sub.add_parser(name, help=help_text, description=help_text[:1].upper() + help_text[1:] + ".",
                          epilog=EXAMPLES[example_key or name], formatter_class=argparse.RawDescriptionHelpFormatter)


def _parser() -> argparse.ArgumentParser:
    from .scenario import CONTACTS, METHODS, REDUCTIONS

    p = _Parser(prog="trainbridge", description="Train-bridge dynamics and impact factors (Au, Wang & Cheung 2001).",
                epilog="Each command has its own help and an example: trainbridge COMMAND --help",
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"trainbridge {_version()}")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND",
                           help="what to do (each command has its own --help)")

    m = _command(sub, "modes", "dead-load state summary and natural frequencies")
    m.add_argument("scenario", help=SCENARIO_HELP)
    m.add_argument("--count", type=int, default=10, help="number of frequencies, lowest first (default 10)")

    b = _command(sub, "bridge", "bridge model tools (export)")
    bsub = b.add_subparsers(dest="bridge_command", required=True, parser_class=_Parser, metavar="TOOL",
                            help="the tool to run")
    be = _command(bsub, "export", "write the bridge model and its dead-load state as JSON")
    be.add_argument("scenario", help=SCENARIO_HELP)
    be.add_argument("--out", required=True, type=_out_path, help="output JSON file (the bridge schema)")

    r = _command(sub, "run", "one train passage: histories, extremes, plots")
    r.add_argument("scenario", help=SCENARIO_HELP + " (a study scenario runs its first run)")
    r.add_argument("--method", choices=METHODS, help="override [solver].method: the coupled solver or an FMU master")
    r.add_argument("--out", required=True, type=_out_path, help=OUT_FOLDER_HELP)
    r.add_argument("--reduction", choices=REDUCTIONS, help=REDUCTION_HELP)
    r.add_argument("--contact", choices=CONTACTS, help=CONTACT_HELP)
    r.add_argument("--allow-large", action="store_true", help=LARGE_HELP)

    c = _command(sub, "compare", "coupled solver vs iterative and explicit masters on one passage")
    c.add_argument("scenario", help=SCENARIO_HELP)
    c.add_argument("--out", required=True, type=_out_path, help=OUT_FOLDER_HELP)
    c.add_argument("--allow-large", action="store_true", help=LARGE_HELP)

    s = _command(sub, "study", "impact-factor study (the paper's section 5), seed study or EN 1991-2 check")
    s.add_argument("scenario", help="study TOML file, or a shipped study: paper, paper_study, paper_seeds, en1991_hslm")
    s.add_argument("--out", required=True, type=_out_path,
                   help="study folder (created, or resumed: finished runs are kept and not run again)")
    s.add_argument("--quick", action="store_true", help="coarse speed grid for a fast overview")
    s.add_argument("--workers", type=int, default=None, help="parallel processes (default: all cores)")
    s.add_argument("--scheduler", default=None,
                   help="address of a running Dask scheduler (tcp://host:port) whose workers have trainbridge installed")
    s.add_argument("--reduction", choices=REDUCTIONS, help=REDUCTION_HELP)
    s.add_argument("--contact", choices=CONTACTS, help=CONTACT_HELP + " for every run of the study")
    s.add_argument("--allow-large", action="store_true", help=LARGE_HELP)

    f = _command(sub, "fmus", "FMU tools (build)")
    fsub = f.add_subparsers(dest="fmus_command", required=True, parser_class=_Parser, metavar="TOOL",
                            help="the tool to run")
    fb = _command(fsub, "build", "build the bridge and vehicle FMUs and system.ssp")
    fb.add_argument("scenario", nargs="?", default="paper", help=SCENARIO_HELP + " (default paper)")
    fb.add_argument("--out", required=True, type=_out_path, help=OUT_FOLDER_HELP)
    fb.add_argument("--jacobians", action="store_true",
                    help="give the FMUs the step Jacobian outputs (dz_dF, dF_dz, ...) for an iterating master that "
                         "uses Newton's method; default without them, for masters that record every output")
    return p


def _dispatch(args: argparse.Namespace) -> int:
    from . import commands

    if args.command == "modes":
        return commands.modes(args.scenario, args.count)
    if args.command == "bridge":
        return commands.export_bridge(args.scenario, args.out)
    if args.command == "run":
        return commands.run(args.scenario, args.out, args.method, allow_large=args.allow_large,
                            reduction=args.reduction, contact=args.contact)
    if args.command == "compare":
        return commands.compare(args.scenario, args.out, allow_large=args.allow_large)
    if args.command == "study":
        return commands.study(args.scenario, args.out, quick=args.quick, workers=args.workers, scheduler=args.scheduler,
                              allow_large=args.allow_large, reduction=args.reduction, contact=args.contact)
    if args.command == "fmus":
        return commands.build_fmus(args.scenario, args.out, jacobians=args.jacobians)
    raise AssertionError(args.command)


def _interrupt_once(_signum, _frame) -> None:
    """SIGINT: interrupt once; the cleanup that follows (stopping a study's workers) is not
    interrupted again by a second Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``trainbridge`` console script."""
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.default_int_handler:  # not when a host program (or program()) set its own
        signal.signal(signal.SIGINT, _interrupt_once)
    try:
        return _main(argv)
    finally:  # a caller in this process (a test, a notebook) keeps its own handling of Ctrl-C
        if previous is signal.default_int_handler:
            signal.signal(signal.SIGINT, previous)


def _main(argv: list[str] | None) -> int:
    verbose = 0
    try:  # Ctrl-C while the heavy modules load is an interruption too, not a traceback
        args = _parser().parse_args(argv)
        verbose = args.verbose
        level = (logging.WARNING, logging.INFO, logging.DEBUG)[min(verbose, 2)]
        logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
        return _dispatch(args)
    except KeyboardInterrupt:
        sys.stderr.write("trainbridge: interrupted\n")
        return 130
    except Exception as exc:  # one message, never a traceback
        from .errors import classify

        code, message = classify(exc)
        if code == EXIT_FAILED and verbose >= 2:
            log.exception("details")
        sys.stderr.write(f"trainbridge: error: {message}\n")
        return code


def program() -> int:
    """Entry point of the ``trainbridge`` program (console script and ``python -m``).

    As :func:`main`, and once the command has ended, Ctrl-C is ignored: an interruption that lands
    while the interpreter shuts down would otherwise kill the process by SIGINT after its results
    are complete, or print a traceback.
    """
    signal.signal(signal.SIGINT, _interrupt_once)
    code = 130
    try:
        code = main()
    except KeyboardInterrupt:  # between the command's end and this frame: it was interrupted
        sys.stderr.write("trainbridge: interrupted\n")
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


if __name__ == "__main__":
    sys.exit(program())
