"""Files written whole, and folders with one writer (issue #58, item 2).

Every file the package writes (configs, results, agents, identifiers, reports, figures)
goes through ``atomic``: it is written to a temporary file beside its place, flushed to
disk, and renamed over it, so that a reader (or the next command after a kill) finds the
old file or the new one, never a torn one. A run or benchmark folder is held by
``FolderLock``: a second writer gets an error naming the process that holds it, and the
lock of a process that is gone is taken over, with a message.

    with atomic(path) as tmp:          # any writer that takes a path
        model.save(tmp)
    write_text(path, text)             # text, JSON, YAML in one call
    with FolderLock(run_dir):          # one writer of the folder at a time
        ...
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

#: the lock file a held folder has
LOCK_NAME = ".roller-racer.lock"


@contextlib.contextmanager
def atomic(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yields a temporary path beside ``path`` (same folder, same suffix) for the block to
    write; when the block ends without an error, the file is flushed to disk and renamed
    over ``path`` (and the folder's entry flushed), so ``path`` holds the old file or the
    whole new one. On an error (a full disk among them) the temporary file is removed and
    ``path`` is left as it was."""
    dest = Path(path)
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(f".{dest.stem}.tmp-{os.getpid()}{dest.suffix}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, dest)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    with contextlib.suppress(OSError):  # (not every file system opens folders)
        fd = os.open(dest.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def save(path: str | os.PathLike[str], writer: Callable[[Path], object]) -> None:
    """``writer(tmp)`` (a model's, a figure's or an array's own save, given a path) writes
    ``path`` whole or not at all (``atomic``)."""
    with atomic(path) as tmp:
        writer(tmp)


def write_text(path: str | os.PathLike[str], text: str) -> None:
    """Writes ``text`` to ``path`` whole or not at all (``atomic``)."""
    with atomic(path) as tmp:
        tmp.write_text(text)


def write_json(path: str | os.PathLike[str], data: Any, indent: int = 2) -> None:
    """Writes ``data`` as JSON to ``path`` whole or not at all."""
    write_text(path, json.dumps(data, indent=indent))


def write_yaml(path: str | os.PathLike[str], data: Any) -> None:
    """Writes ``data`` as YAML (in its own order) to ``path`` whole or not at all."""
    import yaml

    write_text(path, yaml.safe_dump(data, sort_keys=False))


class FolderLocked(RuntimeError):
    """A folder is held by another live process (its lock file names it)."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


class FolderLock:
    """Holds ``folder`` for this process while the block runs: its lock file (``LOCK_NAME``)
    is made exclusively (``O_EXCL``) and names the process (pid, host, command, time). A
    folder another live process holds is ``FolderLocked``, naming the holder; a lock whose
    process is gone on this host is taken over, with a message on stderr. A lock of another
    host is never taken over (its process cannot be checked from here). The lock file is
    removed when the block ends. Re-entrant within one process."""

    _held: dict[Path, int] = {}

    def __init__(self, folder: str | os.PathLike[str], what: str = "folder") -> None:
        self.folder = Path(folder).resolve()
        self.path = self.folder / LOCK_NAME
        self.what = what

    def _holder(self) -> dict[str, Any] | None:
        try:
            return dict(json.loads(self.path.read_text()))
        except (OSError, ValueError, TypeError):
            return None

    def acquire(self) -> None:
        if FolderLock._held.get(self.folder, 0):
            FolderLock._held[self.folder] += 1
            return
        self.folder.mkdir(parents=True, exist_ok=True)
        me = {
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "command": " ".join(sys.argv) or sys.executable,
            "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        for _ in range(3):  # (a holder may be removing its lock as this one looks)
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                holder = self._holder()
                if holder is None:  # torn or being written: give it a moment
                    time.sleep(0.2)
                    holder = self._holder()
                if holder is not None and (
                    holder.get("host") != me["host"] or _alive(int(holder.get("pid", -1)))
                ):
                    raise FolderLocked(
                        f"{self.what} {self.folder} is in use by process {holder.get('pid')} "
                        f"on {holder.get('host')} ({holder.get('command')}, since "
                        f"{holder.get('since')}); wait for it, or stop it"
                    ) from None
                gone = "a torn lock" if holder is None else f"process {holder.get('pid')}"
                print(
                    f"taking over {self.what} {self.folder}: its lock was left by {gone}, "
                    "which is no longer running",
                    file=sys.stderr,
                    flush=True,
                )
                self.path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
                f.flush()
                os.fsync(f.fileno())
            FolderLock._held[self.folder] = 1
            return
        raise FolderLocked(f"{self.what} {self.folder}: could not take its lock")

    def release(self) -> None:
        n = FolderLock._held.get(self.folder, 0)
        if n > 1:
            FolderLock._held[self.folder] = n - 1
            return
        FolderLock._held.pop(self.folder, None)
        holder = self._holder()
        if holder is not None and holder.get("pid") == os.getpid():
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
