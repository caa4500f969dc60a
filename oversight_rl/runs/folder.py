"""A run's folder: a fresh one is unique, one that holds another run is refused, and a start
that fails leaves none behind (a run that fails after its start is marked failed).

The resolvers name Hydra's run folder and output subfolder (``conf/*.yaml``) before Hydra writes
anything: two runs started in the same second get ``<date>`` and ``<date>_2``, and a fresh run
pointed at a folder that holds another one (``hydra.run.dir=<run>``) writes its Hydra files to
``.hydra/refused-<date>``, which :func:`claim` refuses and the command line removes. A
multirun's folder likewise: two started in the same second get ``<date>`` and ``<date>_2``,
and one given a folder that holds another multirun is refused before it writes
(:class:`SweepFolderCheck`).
"""

from __future__ import annotations

import contextlib
import logging
import shutil
from pathlib import Path

from hydra.experimental.callback import Callback

from oversight_rl.runs.job import current
from oversight_rl.runs.record import RunRecord

AUTO = "auto"  # resume=auto: continue, skip or start the run in the job's own folder
RUN_MARKS = ("run_info.json", "summary.json", "checkpoints", ".hydra")  # what shows a run
REFUSED = "refused-"
log = logging.getLogger(__name__)
_announced: list[Path] = []


class Refused(BaseException):
    """A refusal from inside Hydra's machinery before any job starts: a callback, whose
    ``Exception`` Hydra turns into a warning and goes on. :func:`hydra_errors` prints its
    message as the one error line (exit 2)."""


def holds_run(folder: Path | str) -> str | None:
    """The first of :data:`RUN_MARKS` that ``folder`` holds (another run's), None if none."""
    return next((mark for mark in RUN_MARKS if (Path(folder) / mark).exists()), None)


def unique_folder(path: str) -> str:
    """``path``, created now, or ``path_2``, ``path_3``, ... if another run created it first."""
    folder, n = Path(path), 1
    while True:
        try:
            folder.mkdir(parents=True, exist_ok=False)
            return str(folder)
        except FileExistsError:
            n += 1
            folder = Path(f"{path}_{n}")
        except OSError:  # unwritable: Hydra's own mkdir reports it
            return path


def run_of(resume: str) -> Path:
    """The run folder of ``resume``: a run folder, or one of its checkpoint files."""
    path = Path(resume)
    if path.suffix == ".pt" and path.parent.name == "checkpoints":
        path = path.parent.parent
    return path


def resume_folder(resume: str | None, fresh: str) -> str:
    """Hydra's run folder: a resumed run's own, else :func:`unique_folder` of ``fresh`` (also
    for ``resume=auto``, which works in the job's folder, and for a ``resume`` path that does
    not exist, which the run then refuses)."""
    if resume and resume != AUTO and run_of(resume).is_dir():
        return str(run_of(resume))
    return unique_folder(fresh)


def output_subdir(resume: str | None, stamp: str, output_dir: str) -> str:
    """Hydra's output subfolder: ``.hydra`` for a fresh run, ``.hydra/resume-<stamp>`` for a
    resumed one (the config of the run's start stays as it was), ``.hydra/refused-<stamp>``
    when a fresh run's folder holds another run. With ``resume=auto`` the run resumes when its
    folder holds a checkpoint or a ``run_info.json``."""
    folder = Path(output_dir)
    if resume == AUTO:
        if (folder / "checkpoints" / "last.pt").exists() or (folder / "run_info.json").exists():
            return f".hydra/resume-{stamp}"
        return ".hydra"  # a job that never got as far starts again in its folder
    if resume and Path(resume).exists():
        return f".hydra/resume-{stamp}"
    if holds_run(folder) is None:
        try:
            (folder / ".hydra").mkdir(parents=True, exist_ok=False)  # claimed: first come
            return ".hydra"
        except FileExistsError:
            pass
        except OSError:  # unwritable: Hydra's own mkdir reports it
            return ".hydra"
    return f".hydra/{REFUSED}{stamp}"


class SweepFolderCheck(Callback):
    """A multirun (Hydra's callback, ``hydra.callbacks`` of ``conf/*.yaml``) refuses a sweep
    folder that holds another multirun or run, whose ``multirun.yaml`` it would replace, unless
    it continues that multirun's jobs (``resume=auto``). The default ``<date>`` folder is made
    unique (:func:`unique_folder`); this refuses one given as ``hydra.sweep.dir``
    (:class:`Refused`: Hydra turns a callback's errors into warnings)."""

    def on_multirun_start(self, config, **kwargs) -> None:
        if config.get("resume") == AUTO:
            return
        sweep = Path(config.hydra.sweep.dir)
        taken = "multirun.yaml" if (sweep / "multirun.yaml").is_file() else holds_run(sweep)
        if taken is not None:
            resume = ", or continue its jobs with resume=auto" if "resume" in config else ""
            raise Refused(f"hydra.sweep.dir={sweep} already holds a multirun ({taken}); its "
                          f"files are not overwritten: choose another hydra.sweep.dir{resume}")


def evaluated_name(checkpoint: str | None, policy: str) -> str:
    """The folder name of an evaluation: ``checkpoint`` for a trained policy, else the policy."""
    return "checkpoint" if checkpoint else policy


RESOLVERS = {
    "oversight_rl.resume_folder": resume_folder,
    "oversight_rl.unique_folder": unique_folder,
    "oversight_rl.output_subdir": output_subdir,
    "oversight_rl.evaluated_name": evaluated_name,
}


def hydra_dirs() -> tuple[Path, Path] | None:
    """The run folder and Hydra's output subfolder (``.hydra``) of the command's Hydra job, None
    outside one (:mod:`oversight_rl.runs.job`)."""
    job = current()
    return None if job is None else (job.output_dir, job.hydra_dir)


def claim(run_dir: Path | str, instead: str = "another hydra.run.dir") -> None:
    """Refuse to write a fresh run (or a report) into a folder that holds another run.

    Args:
        run_dir: the folder.
        instead: what the message offers in its place.

    Raises:
        ValueError: naming the folder and what it holds.
    """
    run_dir = Path(run_dir)
    dirs = hydra_dirs()
    if dirs is not None and dirs[0].resolve() == run_dir.resolve():  # judged before Hydra wrote
        taken = holds_run(run_dir) if dirs[1].name.startswith(REFUSED) else None
    else:
        taken = holds_run(run_dir)
    if taken is not None:
        raise ValueError(f"{run_dir} already holds a run ({taken}); its files are not "
                         f"overwritten: choose {instead}")


def announce(run_dir: Path | str, what: str) -> Path:
    """Log where the run writes, once its settings are validated (its start).

    A failure before this call is a start-up failure (:func:`remove_startup_leftovers`); one
    after it is recorded in the folder (:func:`record_end`).
    """
    run_dir = Path(run_dir)
    _announced[:] = [run_dir]
    log.info("%s: writing to the run folder %s", what, run_dir)
    return run_dir


def announced() -> Path | None:
    """The run folder announced by the current run, None before :func:`announce`."""
    return _announced[0] if _announced else None


def reset_announcement() -> None:
    _announced.clear()


def _only_startup_files(folder: Path, hydra_dir: Path) -> bool:
    """Whether ``folder`` holds nothing but this job's Hydra subfolder (or an empty ``.hydra``)
    and empty log files."""
    for entry in folder.iterdir():
        if entry == hydra_dir or (entry.name == ".hydra" and entry.is_dir()
                                  and not any(entry.iterdir())):
            continue
        if entry.is_file() and entry.suffix == ".log" and entry.stat().st_size == 0:
            continue
        return False
    return True


def _close_empty_logs(folder: Path, remove: bool) -> None:
    """Close the log handlers that write into ``folder`` (and remove their files if empty)."""
    for handler in logging.getLogger().handlers:
        if isinstance(handler, logging.FileHandler) and Path(handler.baseFilename).parent == folder:
            path = Path(handler.baseFilename)
            if remove and path.is_file() and path.stat().st_size == 0:
                handler.close()
                path.unlink()
            elif not remove:
                handler.close()


def remove_startup_leftovers(keep_folder: bool = False) -> bool:
    """Remove what Hydra created for a job that failed before its run started.

    A resumed or refused run loses this attempt's Hydra subfolder (a subfolder of ``.hydra``)
    and the empty log it opened; a fresh run folder goes if it holds nothing but Hydra's files
    and empty logs (unless ``keep_folder``: a multirun's job, whose failure the study names),
    and so do the empty parent folders it created. Returns whether anything went.
    """
    dirs = hydra_dirs()
    if dirs is None or announced() is not None:
        return False
    out, hydra_dir = dirs
    for handler in logging.getLogger().handlers:
        handler.flush()
    nested = hydra_dir.parent != out
    if nested and hydra_dir.is_dir():  # .hydra/resume-<date> or .hydra/refused-<date>
        shutil.rmtree(hydra_dir, ignore_errors=True)
        with contextlib.suppress(OSError):
            hydra_dir.parent.rmdir()  # a .hydra of its own, empty now
    if keep_folder or not out.is_dir() or not _only_startup_files(out, hydra_dir):
        if nested:
            _close_empty_logs(out, remove=True)
        return nested
    _close_empty_logs(out, remove=False)  # the log file goes with its folder
    shutil.rmtree(out, ignore_errors=True)
    cwd = Path.cwd().resolve()
    parent = out.resolve().parent
    while parent != cwd and cwd in parent.parents and not any(parent.iterdir()):
        parent.rmdir()  # outputs/train/<algo> that this run created
        parent = parent.parent
    return True


def record_end(status: str, error: BaseException | None = None) -> None:
    """Record in the announced run's ``run_info.json`` how it ended after its start (``failed``,
    with the error, ``interrupted`` or ``terminated``); nothing before the start, whose
    leftovers go instead."""
    run_dir = announced()
    if run_dir is None or not run_dir.is_dir():
        return
    try:
        record = RunRecord.read(run_dir) or RunRecord.new(run_dir, None)
    except ValueError:  # a record cut short: the run's end is still recorded
        record = RunRecord.new(run_dir, None)
    record.fields["status"] = status
    if error is not None:
        record.fields["error"] = f"{type(error).__name__}: {' '.join(str(error).split())}"
    record.write()
