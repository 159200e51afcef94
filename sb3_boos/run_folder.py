"""What a run folder holds besides checkpoints: its lock and its evaluation log (``evaluations.csv`` and ``.npz``).

The evaluation log is rewritten whole and atomically at every evaluation (a run has at most a few hundred rows), so
that a kill leaves the old or the new file, never a cut row; rows are unique by step, and a resumed run drops the
rows after its checkpoint before it evaluates them again.
"""

from __future__ import annotations

import csv
import fcntl
import io
import os
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_boos.checkpoints import write_text_atomically

CSV_FIELDS = ("timesteps", "env_steps", "success_rate", "mean_return", "n_episodes")
LOCK_FILE = ".lock"
DONE_FILE = "done"  # written last: a run folder with it is a finished run


def is_finished(run_dir: str | Path) -> bool:
    """Whether the run in ``run_dir`` ran to its end (its ``done`` file exists)."""
    return (Path(run_dir) / DONE_FILE).is_file()


class RunLockedError(RuntimeError):
    """Another process holds the run folder's lock."""


class RunLock:
    """An exclusive lock on a run folder, held while a ``train`` process works in it.

    ``flock`` on ``<run>/.lock`` (the file holds the holder's host and pid, for the error message). The kernel
    releases the lock when its process dies, even by SIGKILL, so a killed run never leaves a stale lock behind for
    ``--resume`` to clean up; an ``O_EXCL`` file would, and deleting a stale one races with a second resumer.

    :param folder: the run folder
    """

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / LOCK_FILE
        self._descriptor: int | None = None

    def acquire(self) -> None:
        """Take the lock or raise :class:`RunLockedError` naming the holder."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            descriptor = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(descriptor, 200, 0).decode(errors="replace").strip() or "unknown process"
                os.close(descriptor)
                raise RunLockedError(
                    f"The run folder {self.path.parent} is in use by another train process ({holder}). Wait for it "
                    "to finish or stop it; two processes in one run folder would write over each other."
                ) from None
            # The holder before us may have unlinked the file between our open and our lock: lock the live file.
            try:
                if os.stat(self.path).st_ino == os.fstat(descriptor).st_ino:
                    break
            except FileNotFoundError:
                pass
            os.close(descriptor)
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"host {socket.gethostname()}, pid {os.getpid()}\n".encode(), 0)
        self._descriptor = descriptor

    def release(self) -> None:
        """Give the lock back and remove the lock file."""
        if self._descriptor is None:
            return
        self.path.unlink(missing_ok=True)  # while still locked: a waiting process then re-opens the new file
        os.close(self._descriptor)
        self._descriptor = None

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *_: Any) -> None:
        self.release()


@dataclass
class EvaluationRow:
    """One evaluation: steps, sticky success and return of every episode."""

    timesteps: int  # agent steps
    env_steps: int  # simulator steps: agent steps x action repeat
    successes: np.ndarray  # (n_episodes,) bool
    returns: np.ndarray  # (n_episodes,) float
    lengths: np.ndarray  # (n_episodes,) int

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.successes))

    @property
    def mean_return(self) -> float:
        return float(np.mean(self.returns))


class EvaluationLog:
    """``evaluations.csv`` (one row per evaluation) and ``evaluations.npz`` (SB3 ``EvalCallback``'s format).

    The npz holds ``timesteps`` (agent steps), ``results`` (episode returns), ``ep_lengths`` and ``successes``, each
    ``(n_evaluations, n_episodes)`` as ``EvalCallback`` writes them, plus ``env_steps``, so that rl-zoo's plotting
    scripts read our runs.

    :param folder: the run folder
    """

    def __init__(self, folder: Path) -> None:
        self.csv_path = Path(folder) / "evaluations.csv"
        self.npz_path = Path(folder) / "evaluations.npz"
        self.rows: list[EvaluationRow] = self._read_npz() if self.npz_path.is_file() else []

    def append(self, row: EvaluationRow) -> None:
        """Add a row (its step must be after the last) and rewrite both files atomically."""
        if self.rows and row.timesteps <= self.rows[-1].timesteps:
            raise ValueError(
                f"Evaluation at step {row.timesteps} after one at step {self.rows[-1].timesteps} in {self.csv_path}."
            )
        self.rows.append(row)
        self._write()

    def truncate(self, timesteps: int) -> None:
        """Drop the rows after ``timesteps`` (a resumed run evaluates them again) and rewrite the files."""
        self.rows = [row for row in self.rows if row.timesteps <= timesteps]
        self._write()  # also makes the csv agree with the npz again after a write that failed between the two

    def _write(self) -> None:
        n = max((len(row.successes) for row in self.rows), default=0)

        def padded(values: np.ndarray, fill: Any) -> np.ndarray:
            return np.concatenate([values, np.full(n - len(values), fill, values.dtype)])

        shape = (len(self.rows), n)
        arrays = {
            "timesteps": np.array([row.timesteps for row in self.rows], np.int64),
            "env_steps": np.array([row.env_steps for row in self.rows], np.int64),
            "results": np.array([padded(row.returns.astype(np.float64), np.nan) for row in self.rows]).reshape(shape),
            "ep_lengths": np.array([padded(row.lengths.astype(np.int64), 0) for row in self.rows], np.int64).reshape(shape),
            "successes": np.array([padded(row.successes.astype(bool), False) for row in self.rows], bool).reshape(shape),
            "n_episodes": np.array([len(row.successes) for row in self.rows], np.int64),
        }
        temporary = self.npz_path.with_name(self.npz_path.name + ".tmp.npz")
        try:
            np.savez(temporary, **arrays)
            with open(temporary, "rb") as file:
                os.fsync(file.fileno())
            os.replace(temporary, self.npz_path)
        except BaseException:
            temporary.unlink(missing_ok=True)
            raise
        text = io.StringIO()
        writer = csv.writer(text, lineterminator="\n")
        writer.writerow(CSV_FIELDS)
        for row in self.rows:
            writer.writerow([row.timesteps, row.env_steps, f"{row.success_rate:.6f}", f"{row.mean_return:.6f}",
                             len(row.successes)])  # fmt: skip
        write_text_atomically(self.csv_path, text.getvalue())

    def _read_npz(self) -> list[EvaluationRow]:
        try:
            with np.load(self.npz_path) as data:
                arrays = {key: data[key] for key in data.files}
        except Exception as error:
            raise ValueError(f"{self.npz_path} cannot be read ({type(error).__name__}: {error}).") from error
        rows = []
        for i, n in enumerate(arrays["n_episodes"]):
            rows.append(EvaluationRow(int(arrays["timesteps"][i]), int(arrays["env_steps"][i]),
                                      arrays["successes"][i, :n], arrays["results"][i, :n],
                                      arrays["ep_lengths"][i, :n]))  # fmt: skip
        return rows


def remove_temporary_files(folder: Path) -> list[Path]:
    """Delete the temporary files an interrupted atomic write left in a run folder."""
    removed = []
    for pattern in ("*.tmp", "*.tmp.npz", "*.zip.partial"):
        for path in Path(folder).glob(pattern):
            path.unlink()
            removed.append(path)
    return removed


def read_evaluations(path: str | Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv``; a step that appears twice is an error naming the file."""
    path = Path(path)
    with open(path, newline="") as file:
        rows = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(file)]
    steps = [row["timesteps"] for row in rows]
    duplicates = sorted({s for s in steps if steps.count(s) > 1})
    if duplicates:
        raise ValueError(f"{path} has more than one row for step(s) {[int(s) for s in duplicates]}: one row per step.")
    return rows
