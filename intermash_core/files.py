"""Safe file writing: atomic replace, append-only JSON lines, folder locks, output-path checks, content hashes,
the project cache folder.

Every file intermash writes gets the permissions the user's umask gives a new file (``0o666 & ~umask``), whether
it is written atomically (a temporary file renamed over the target) or appended to.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import socket
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from .errors import UsageError


def _umask() -> int:
    try:  # Linux reports it without changing it
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _UMASK_LOCK:  # elsewhere os.umask can only be read by setting it; restore it at once
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def _new_file_mode() -> int:
    """The mode a new file gets under the current umask (``open`` uses ``0o666 & ~umask``)."""
    return 0o666 & ~_umask()


_UMASK_LOCK = threading.Lock()

__all__ = [
    "canonical_safetensors",
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "append_jsonl",
    "read_jsonl",
    "repair_jsonl_tail",
    "folder_lock",
    "FolderLockedError",
    "check_output_folder",
    "check_output_file",
    "sha256_file",
    "sha256_bytes",
    "cache_dir",
]


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same folder and an atomic rename.

    A crash leaves either the old file or the new one, never a partial file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.chmod(
            tmp, _new_file_mode()
        )  # mkstemp creates 0600; give the file the umask's mode like open() does
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def canonical_safetensors(data: bytes) -> bytes:
    """The same safetensors file with its JSON header in sorted key order (byte-identical across processes).

    The safetensors writer keeps the header in a hash map whose order changes from one process to the next, so
    the same tensors and metadata gave different bytes (and checksums) on every run. Tensor data offsets count
    from the end of the header, so re-serialising the header (padded to 8 bytes, as the format requires) leaves
    the data untouched.
    """
    import struct

    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    text = json.dumps(header, sort_keys=True, separators=(",", ":"), ensure_ascii=False).encode()
    text += b" " * (-len(text) % 8)
    return struct.pack("<Q", len(text)) + text + data[8 + n :]


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any, indent: int = 2) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=indent, sort_keys=False) + "\n")


def replace_folder(out: str | os.PathLike, tmp: str | os.PathLike) -> Path:
    """Put the finished folder ``tmp`` in place of ``out``; a previous ``out`` is moved aside first and deleted
    only once ``tmp`` is in place (a crash leaves the old folder or the new one, never neither)."""
    import shutil

    out, tmp = Path(out), Path(tmp)
    if out.exists():
        old = out.with_name(f".{out.name}.old")
        if old.exists():
            shutil.rmtree(old)
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old)
    else:
        tmp.rename(out)
    return out


def append_jsonl(path: str | os.PathLike, rows: Iterable[dict]) -> None:
    """Append rows as JSON lines and flush them to disk (one ``write`` per row, so rows stay whole)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        for row in rows:
            f.write(json.dumps(row) + "\n")
        f.flush()
        os.fsync(f.fileno())


def repair_jsonl_tail(path: str | os.PathLike) -> int:
    """Truncate a JSON-lines file after its last complete line; returns the number of bytes dropped.

    A crash in the middle of an append leaves a last line without its newline; appending after it would glue the
    next row to the torn one (and lose both). Call this before appending to a file a crashed run may have left.
    """
    path = Path(path)
    if not path.is_file():
        return 0
    with open(path, "r+b") as f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        pos = size
        block = 65536
        while pos > 0:
            start = max(0, pos - block)
            f.seek(start)
            chunk = f.read(pos - start)
            k = chunk.rfind(b"\n")
            if k >= 0:
                keep = start + k + 1
                break
            pos = start
        else:
            keep = 0
        if keep == size:
            return 0
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
    return size - keep


def read_jsonl(path: str | os.PathLike) -> Iterator[dict]:
    """Yield the complete rows of a JSON-lines file; a torn last line (from a crash) is skipped."""
    path = Path(path)
    if not path.exists():
        return
    with open(path, encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                yield json.loads(line)
            except json.JSONDecodeError:
                continue


class FolderLockedError(UsageError):
    """Another process holds the lock of an output folder (the message names the process and its host)."""


_HELD: dict[str, list] = {}  # resolved lock path -> [file object, depth]: re-entrant within a process
_HELD_LOCK = threading.Lock()
LOCK_NAME = ".intermash.lock"


@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, what: str = "this folder"):
    """Hold an exclusive lock on ``folder`` (created if needed) for the duration of the ``with`` block.

    The lock is ``fcntl.flock`` on ``folder/.intermash.lock``, so the operating system releases it when the
    holder dies (a crashed or killed run never leaves a stale lock). The holder's pid, host and start time are
    written into the lock file; a second process gets a :class:`FolderLockedError` naming them. Re-entrant within
    one process (nested ``with`` blocks on the same folder share the lock).
    """
    import fcntl

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock_path = folder / LOCK_NAME
    key = str(lock_path.resolve())
    with _HELD_LOCK:
        held = _HELD.get(key)
        if held is not None:
            held[1] += 1
    if held is not None:
        try:
            yield lock_path
        finally:
            with _HELD_LOCK:
                held[1] -= 1
        return
    f = open(lock_path, "a+", encoding="utf-8")  # noqa: SIM115 - closed in the finally below
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "another process"
            raise FolderLockedError(
                f"{folder} is in use by {holder} ({what}); wait for it to finish, stop it, or use another "
                f"output folder"
            ) from None
        f.seek(0)
        f.truncate()
        f.write(
            f"process {os.getpid()} on host {socket.gethostname()} "
            f"(since {time.strftime('%Y-%m-%d %H:%M:%S')})\n"
        )
        f.flush()
        with _HELD_LOCK:
            _HELD[key] = [f, 1]
        try:
            yield lock_path
        finally:
            with _HELD_LOCK:
                _HELD.pop(key, None)
            with contextlib.suppress(OSError):
                f.seek(0)
                f.truncate()
                f.flush()
            fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    finally:
        f.close()


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _writable(folder: Path) -> bool:
    """Whether a file can be created in ``folder`` (tried, so it holds for root and read-only mounts too)."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, tmp = tempfile.mkstemp(prefix=".intermash-probe.", dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(tmp)
    return True


def check_request(path: str | os.PathLike, request: dict, what: str, fix: str) -> Path:
    """The run identity of a resumable work folder: ``path`` (a JSON file) must hold ``request`` (``{"options":
    {...}, other keys}``), or is written with it when missing (its folder created). A different one is a
    :class:`UsageError` naming the differing options (and other keys), then ``what`` and ``fix``. An unreadable
    file counts as different."""
    path = Path(path)
    request = json.loads(json.dumps(request))  # as it reads back (tuples become lists)
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        return atomic_write_json(path, request)
    try:
        old = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        old = {}
    if old != request:
        a, b = old.get("options", {}), request.get("options", {})
        keys = sorted(k for k in {*a, *b} if a.get(k) != b.get(k))
        keys += sorted(k for k in {*old, *request} - {"options"} if old.get(k) != request.get(k))
        raise UsageError(f"{path.parent}: {what} (differs in {keys}); {fix}")
    return path


def check_output_folder(path: str | os.PathLike, option: str = "--out") -> Path:
    """Check, before any work, that ``path`` can be an output folder: not an existing file, and writable (or
    creatable in a writable parent). Raises :class:`UsageError` naming ``option`` and the path."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option} {path} exists and is not a folder; give a folder path")
    base = _nearest_existing(path.absolute())
    if not base.is_dir():
        raise UsageError(f"{option} {path}: {base} is a file, so the folder cannot be created there")
    if not _writable(base):
        what = "the folder" if base == path.absolute() else f"its parent {base}"
        raise UsageError(f"{option} {path}: {what} is not writable; choose a writable location")
    return path


def check_output_file(path: str | os.PathLike, option: str = "--out", what: str = "file") -> Path:
    """Check, before any work, that ``path`` can be written as a file: not a folder, its folder writable (or
    creatable in a writable parent). Raises :class:`UsageError` naming ``option`` and the path."""
    path = Path(path)
    if path.is_dir():
        raise UsageError(f"{option} {path} is a folder; give the path of a {what}")
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"{option} {path} exists and is not writable")
    parent = path.absolute().parent
    base = _nearest_existing(parent)
    if not base.is_dir():
        raise UsageError(f"{option} {path}: {base} is a file, so the folder {parent} cannot be created")
    if not _writable(base):
        raise UsageError(f"{option} {path}: the folder {base} is not writable; choose a writable location")
    return path


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def cache_dir(*parts: str) -> Path:
    """Return (and create) a folder in intermash's cache.

    The cache root is ``INTERMASH_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/intermash``, else
    ``~/.cache/intermash``. The Makefile points it at ``.cache/`` inside the project.
    """
    root = os.environ.get("INTERMASH_CACHE_DIR")
    if root:
        base = Path(root)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME")
        base = Path(xdg) / "intermash" if xdg else Path.home() / ".cache" / "intermash"
    d = base.joinpath(*parts)
    d.mkdir(parents=True, exist_ok=True)
    return d
