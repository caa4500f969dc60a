"""What every command line shares: logging, one-line errors, interrupts and start-up leftovers.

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
  invalid run (:class:`~oversight_rl.run_folder.InvalidRunError`) exits 1; with
  ``HYDRA_FULL_ERROR=1`` they are re-raised with their traceback instead, and inside a
  multirun they are logged and re-raised so that Hydra marks that job failed and runs the
  others;
* a failure before the run announced its folder (:func:`~oversight_rl.runs.folder.announce`)
  removes the Hydra run folder if it holds nothing but ``.hydra/`` and the log file, so that a
  refused start leaves no empty folder behind; a failure after it marks the run failed in its
  ``run_info.json``;
* Ctrl-C exits 130 and SIGTERM 143 with one line (the entry point's own handler, e.g.
  training's, says where it stopped and how to resume) instead of a traceback.
"""

from __future__ import annotations

import functools
import logging
import sys
from collections.abc import Callable
from typing import Any

from hydra.errors import HydraException
from omegaconf import DictConfig
from omegaconf.errors import OmegaConfBaseException
from tqdm.contrib.logging import logging_redirect_tqdm

from oversight_rl import run_folder
from oversight_rl.hydra_cli import check_hydra_job, is_setting_error, one_line
from oversight_rl.hydra_cli import full_error as _full_error
from oversight_rl.run_folder import InvalidRunError
from oversight_rl.runs import folder, job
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
    if _full_error():
        raise err
    if _in_multirun():  # one line in the job's log; Hydra marks the job failed and goes on
        if not folder.remove_startup_leftovers(keep_folder=True):  # a refused job's .hydra/
            _log_to_files(logging.ERROR, message)  # (not into the log of the run it met)
        raise err
    if isinstance(err, FileNotFoundError) and err.filename and str(err.filename) not in message:
        message = f"{message}: {err.filename}"
    if not folder.remove_startup_leftovers():
        _log_to_files(logging.ERROR, message)
    sys.stdout.flush()
    print(f"error: {message}", file=sys.stderr, flush=True)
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
        run_folder.git_commit()  # the source at the command's start is what run_info records
        hydra_task = bool(args) and isinstance(args[0], DictConfig)
        with job.running(hydra_task):  # the job's settings, for this call only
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
        if _full_error():
            raise
        _log_to_files(logging.WARNING, str(err))
        _flush_logs()
        print(str(err), file=sys.stderr, flush=True)
        raise SystemExit(exit_code(err.signum)) from None
    except KeyboardInterrupt as err:
        if _full_error():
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
