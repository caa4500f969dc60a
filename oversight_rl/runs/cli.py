"""A command's shell: logging, one-line errors (its own and Hydra's), interrupts and start-up
leftovers.

:func:`entry_point` wraps the task function of ``train``, ``evaluate`` and ``solve`` (inside
Hydra's job, so that Hydra never sees these errors) and the ``main`` of ``compare`` and
``bench``:

* the project's messages go through :mod:`logging` (Hydra's job logging prints INFO to the
  console and writes ``<run>/<job>.log``); warnings are captured into the same log; while the
  command runs, console lines are written above its progress bars (``logging_redirect_tqdm``),
  not glued to them;
* the Hydra job's settings (its folder, overrides, mode) are read for the call only
  (:mod:`oversight_rl.runs.job`): a library call after a command never takes them for its own;
* a bad setting or input (``ValueError``, including ``CheckpointError``, and
  ``FileNotFoundError``) prints ``error: <message>`` on one line to stderr and exits 2; an
  invalid run (:class:`~oversight_rl.evaluation.summary.InvalidRunError`) exits 1; with
  ``HYDRA_FULL_ERROR=1`` they are re-raised with their traceback instead, and inside a
  multirun they are logged and re-raised so that Hydra marks that job failed and runs the
  others;
* a failure before the run announced its folder (:func:`~oversight_rl.runs.folder.announce`)
  removes the Hydra run folder if it holds nothing but ``.hydra/`` and the log file, so that a
  refused start leaves no empty folder behind; a failure after it marks the run failed in its
  ``run_info.json``;
* Ctrl-C exits 130 and SIGTERM 143 with one line (the entry point's own handler, e.g.
  training's, says where it stopped and how to resume) instead of a traceback;
* the error line is a line of its own: a progress bar still drawn is closed first;
* a reader that closes the pipe early (``--help | head -1``) ends the command quietly (exit
  141, as a shell reports a process ended by SIGPIPE), without Python's ``BrokenPipeError``
  lines.

Hydra's side:

* :func:`hydra_errors` decorates a ``hydra.main`` function: Hydra's own mistakes (an unknown key
  or option, a wrong type, a run folder that cannot be made) print one ``error:`` line and
  exit 2 like the command's own errors, instead of Hydra's multi-line report (exit 1);
* :func:`check_hydra_job` refuses what Hydra lets through but nothing would read: a
  ``+key=value`` override of a key that no schema knows, a mandatory value left unset;
* :func:`one_line` is the message of any error on one line, without Hydra's decoration (an
  override that Hydra's lexer cannot read, e.g. a non-ASCII value without quotes, says how to
  quote it);
* :class:`Refused` is a refusal from a Hydra callback (which may not raise an ``Exception``).

``HYDRA_FULL_ERROR=1`` keeps Hydra's behaviour and every traceback.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import os
import sys
from collections.abc import Callable, Iterator
from typing import Any

from hydra.errors import HydraException
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException
from tqdm.contrib.logging import logging_redirect_tqdm

from oversight_rl.evaluation.summary import InvalidRunError
from oversight_rl.runs import folder, job
from oversight_rl.runs.folder import Refused
from oversight_rl.runs.record import git_commit
from oversight_rl.runs.stop import (
    STATUS,
    RunInterrupted,
    exit_code,
    signal_of,
    terminate_like_interrupt,
)

log = logging.getLogger(__name__)

EXIT_INVALID_RUN = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141
# set while hydra_errors asks Hydra (through HYDRA_FULL_ERROR=1) to raise its own errors instead
# of printing them: the user did not ask for tracebacks
_ONE_LINE = "OVERSIGHT_RL_ONE_LINE_ERRORS"
_NOISE = ("full_key:", "object_type=", "reference_type=", "Config search path", "provider=",
          "Set the environment variable HYDRA_FULL_ERROR", "See https://hydra.cc")


def full_error() -> bool:
    """Whether the user asked for tracebacks (``HYDRA_FULL_ERROR=1``)."""
    return os.environ.get("HYDRA_FULL_ERROR") == "1" and os.environ.get(_ONE_LINE) != "1"


def is_setting_error(err: BaseException) -> bool:
    """Whether a ``TypeError`` was raised by the project's own checks (a setting of the wrong
    kind), not by a wrong call somewhere (a bug, whose traceback is kept)."""
    tb = err.__traceback__
    while tb is not None and tb.tb_next is not None:
        tb = tb.tb_next
    module = tb.tb_frame.f_globals.get("__name__", "") if tb is not None else ""
    return module.startswith("oversight_rl.")


def one_line(err: BaseException) -> str:
    """The message of ``err`` on one line, without Hydra's and OmegaConf's decoration (the
    config search path, ``full_key:`` lines, the HYDRA_FULL_ERROR hint); an option that Hydra
    cannot find lists the available ones; a wrapped error (``instantiate``) shows its cause.

    Examples:
        >>> one_line(ValueError("eval.paths=0 is out of range;\\n  allowed: integers in [2, inf)"))
        'eval.paths=0 is out of range; allowed: integers in [2, inf)'
    """
    from hydra.errors import InstantiationException, MissingConfigException

    cause = err.__cause__
    if isinstance(err, InstantiationException) and isinstance(
            cause, (ValueError, TypeError, OSError, OmegaConfBaseException)):
        return one_line(cause)
    text = str(err)
    if isinstance(err, MissingConfigException) and "Could not find '" in text:
        wanted = text.split("Could not find '", 1)[1].split("'", 1)[0]
        group, _, option = wanted.rpartition("/")
        options = [ln.strip() for ln in text.splitlines() if ln.startswith("\t")
                   and "provider=" not in ln]
        if group:
            return (f"{group}={option} is not an option of {group}; allowed: "
                    f"{', '.join(options) or '(none)'}")
    if isinstance(cause, OmegaConfBaseException) and str(cause) not in text:
        text = f"{text}\n{cause}"
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    lines = [ln for ln in lines if not ln.startswith(_NOISE)]
    if lines and lines[0].startswith(_LEXER):  # "LexerNoViableAltException: key=value" (and ^)
        override = lines[0].split(": ", 1)[-1]
        return (f"cannot read the override {override}: {_QUOTE}")
    message = "; ".join(ln.rstrip(";") for ln in lines) or type(err).__name__
    if isinstance(err, OSError) and err.filename and str(err.filename) not in message:
        message = f"{message}: {err.filename}"
    return message


_LEXER = ("LexerNoViableAltException", "token recognition error")
_QUOTE = ("Hydra reads only ASCII letters, digits and a few signs unquoted; quote a value with "
          "others (é, a full-width digit or comma, a dash for a minus), e.g. "
          "\"hydra.run.dir='résultats'\" in the shell")


def print_error(message: str) -> None:
    """``error: <message>`` on a line of its own on stderr: a progress bar still drawn is closed
    first (its line would otherwise continue with the error)."""
    from tqdm import tqdm

    for bar in list(getattr(tqdm, "_instances", ())):
        bar.close()
    sys.stdout.flush()
    print(f"error: {message}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def reader_may_close() -> Iterator[None]:
    """A reader that closed stdout's pipe (``--help | head -1``) ends the command with exit 141
    and no ``BrokenPipeError`` lines (Python prints them when it flushes stdout at exit, logging
    a "Logging error" for each log line after the reader left). A log line that meets the closed
    pipe sends the rest of the output nowhere; the command still finishes its files."""
    closed = []
    original = logging.Handler.handleError

    def handle_error(handler: logging.Handler, record: logging.LogRecord) -> None:
        if isinstance(sys.exc_info()[1], BrokenPipeError):
            closed.append(record)
            _stdout_to_devnull()
        else:
            original(handler, record)

    logging.Handler.handleError = handle_error  # type: ignore[method-assign]
    try:
        try:
            yield
        finally:
            logging.Handler.handleError = original  # type: ignore[method-assign]
            sys.stdout.flush()
    except BrokenPipeError:
        _stdout_to_devnull()
        raise SystemExit(EXIT_BROKEN_PIPE) from None
    if closed:
        raise SystemExit(EXIT_BROKEN_PIPE)


def _stdout_to_devnull() -> None:
    """What is still to be written to stdout (its buffer too, at exit) goes nowhere."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def _override_key_error(err: BaseException) -> str | None:
    """``<key> is not a setting ...`` for Hydra's "Could not override" of a key no schema knows
    (instead of its hint to add the key with ``+``, which nothing would read)."""
    text = str(err)
    if not text.startswith("Could not override '"):
        return None
    cause = err.__cause__
    if cause is None or "not in struct" not in str(cause) and "not in '" not in str(cause):
        return None  # another problem with that key (a wrong type): keep Hydra's message
    key = text.split("'", 2)[1]
    object_type = getattr(cause, "object_type", None)
    fields = getattr(object_type, "__dataclass_fields__", None)
    allowed = f"; allowed: {', '.join(fields)}" if fields else ""
    parent = key.rpartition(".")[0]
    return f"{key} is not a setting of {parent or 'the command'}{allowed}"


def hydra_errors(main: Callable[..., Any]) -> Callable[..., Any]:
    """Decorate a ``hydra.main`` function (see the module docstring). A multirun's failed job,
    which Hydra re-raises after the other jobs ran, is reported the same way."""

    @functools.wraps(main)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if args or kwargs or full_error():
            return main(*args, **kwargs)
        saved = {k: os.environ.get(k) for k in ("HYDRA_FULL_ERROR", _ONE_LINE)}
        os.environ["HYDRA_FULL_ERROR"] = os.environ[_ONE_LINE] = "1"
        try:
            with reader_may_close():
                return main()
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr, flush=True)
            raise SystemExit(EXIT_INTERRUPTED) from None
        except Refused as err:
            print_error(str(err))
            raise SystemExit(EXIT_BAD_INPUT) from None
        except Exception as err:  # noqa: BLE001 - every error becomes one line
            message = _override_key_error(err) or one_line(err)
            if isinstance(err, OSError) and err.filename:  # Hydra could not make the folder
                message = (f"cannot write {err.filename} ({err.strerror}); allowed: a writable "
                           "hydra.run.dir (or run the command from a writable folder)")
            if any(a in ("-m", "--multirun") for a in sys.argv[1:]):
                message = f"a job of the multirun failed (the others ran): {message}"
            print_error(message)
            code = EXIT_INVALID_RUN if isinstance(err, InvalidRunError) else EXIT_BAD_INPUT
            raise SystemExit(code) from None
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value

    return wrapper


def check_hydra_job(cfg: DictConfig) -> None:
    """Refuse a ``+key=value`` (or ``++key=value``) override of a key that no schema knows and
    a mandatory value left unset (``???``). Group selections (``+experiment=seeds``) and
    ``hydra.*`` keys are Hydra's own."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    command = job.current()
    if command is None:  # not a command's Hydra job
        return
    overrides = OverridesParser.create().parse_overrides(list(command.overrides))
    check_added_keys(cfg, overrides, set(command.choices), command.name)
    missing = sorted(OmegaConf.missing_keys(cfg))
    if missing:
        raise ValueError(
            f"{missing[0]} is not set and has no default; set {missing[0]}=<value> on the "
            "command line"
        )


def check_added_keys(cfg: DictConfig, overrides: list, groups: set[str], command: str) -> None:
    """Refuse an added key (``+key=value``, ``++key=value`` of a key that no schema has) among
    Hydra's parsed ``overrides`` of the composed ``cfg``; ``groups`` are the config groups
    (``+group=option`` selects an option)."""
    for override in overrides:
        if not (override.is_add() or override.is_force_add()):
            continue
        key = override.key_or_group
        if key == "hydra" or key.startswith("hydra.") or key.split("@")[0] in groups:
            continue
        parent_key, _, leaf = key.rpartition(".")
        parent = OmegaConf.select(cfg, parent_key) if parent_key else cfg
        schema = OmegaConf.get_type(parent) if isinstance(parent, DictConfig) else None
        fields = getattr(schema, "__dataclass_fields__", None)
        if override.is_force_add() and fields is not None and leaf in fields:
            continue  # ++ on a setting that exists: an ordinary override
        if fields is not None:
            allowed = list(fields)
        elif isinstance(parent, DictConfig):
            allowed = [str(k) for k in parent if k not in (leaf, "hydra")]
        else:
            allowed = []
        sign = "++" if override.is_force_add() else "+"
        raise ValueError(
            f"{key} is not a setting of {parent_key or command}; allowed: "
            f"{', '.join(allowed)} ({sign}{key}=... adds a key that nothing reads)"
        )


def _flush_logs() -> None:
    for handler in logging.getLogger().handlers:
        handler.flush()


def _log_to_files(level: int, message: str) -> None:
    """Write ``message`` to the log files only (the console line goes to stderr)."""
    record = log.makeRecord(log.name, level, __file__, 0, message, None, None)
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler):
            handler.handle(record)


def _in_multirun() -> bool:
    """Whether this is one job of a Hydra multirun (whose other jobs must still run)."""
    command = job.current()
    return command is not None and command.multirun


def _fail(err: BaseException, code: int) -> None:
    message = one_line(err)
    if full_error():
        raise err
    if _in_multirun():  # one line in the job's log; Hydra marks the job failed and goes on
        if not folder.remove_startup_leftovers(keep_folder=True):  # a refused job's .hydra/
            _log_to_files(logging.ERROR, message)  # (not into the log of the run it met)
        raise err
    if isinstance(err, FileNotFoundError) and err.filename and str(err.filename) not in message:
        message = f"{message}: {err.filename}"
    if not folder.remove_startup_leftovers():
        _log_to_files(logging.ERROR, message)
    print_error(message)
    raise SystemExit(code)


def setup_logging() -> None:
    """INFO messages on the console when no logging is configured (argparse commands); warnings
    through logging in every case (``logging.captureWarnings``)."""
    root = logging.getLogger()
    if not root.handlers:
        logging.basicConfig(level=logging.INFO, format="%(message)s", stream=sys.stdout)
    elif root.level > logging.INFO or root.level == logging.NOTSET:
        root.setLevel(logging.INFO)
    logging.captureWarnings(True)
    # torchrl's own coloured console handler prints INFO lines (a replay storage's creation)
    # beside the command's messages; its warnings still show
    logging.getLogger("torchrl").setLevel(logging.WARNING)


def entry_point(func: Callable[..., Any]) -> Callable[..., Any]:
    """Decorate a command's task function (see the module docstring)."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        setup_logging()
        folder.reset_announcement()
        git_commit()  # the source at the command's start is what run_info records
        hydra_task = bool(args) and isinstance(args[0], DictConfig)
        with reader_may_close(), job.running(hydra_task):  # the job's settings, for this call
            return _run(func, hydra_task, args, kwargs)

    return wrapper


def _run(func: Callable[..., Any], hydra_task: bool, args: tuple, kwargs: dict) -> Any:
    """Run a command's task function; its errors, interrupts and failures as the module
    docstring says."""
    try:
        with terminate_like_interrupt(), logging_redirect_tqdm():  # log lines above the bars
            if hydra_task:
                check_hydra_job(args[0])  # +key=value that nothing reads, unset ???
            return func(*args, **kwargs)
    except InvalidRunError as err:
        _fail(err, EXIT_INVALID_RUN)
    except (ValueError, FileNotFoundError, OSError, HydraException,
            OmegaConfBaseException) as err:
        folder.record_end("failed", err)
        _fail(err, EXIT_BAD_INPUT)
    except TypeError as err:  # a setting of the wrong kind (the project's checks) only
        if not is_setting_error(err):
            folder.record_end("failed", err)
            raise
        folder.record_end("failed", err)
        _fail(err, EXIT_BAD_INPUT)
    except RunInterrupted as err:
        if full_error():
            raise
        _log_to_files(logging.WARNING, str(err))
        _flush_logs()
        print(str(err), file=sys.stderr, flush=True)
        raise SystemExit(exit_code(err.signum)) from None
    except KeyboardInterrupt as err:
        if full_error():
            raise
        folder.remove_startup_leftovers()
        signum = signal_of(err)
        where = folder.announced()
        folder.record_end(STATUS[signum])
        line = STATUS[signum] + (f"; the run folder {where} is incomplete" if where else "")
        print(line, file=sys.stderr, flush=True)
        raise SystemExit(exit_code(signum)) from None
    except Exception as err:
        folder.record_end("failed", err)
        raise
