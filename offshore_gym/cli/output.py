"""The run folder of a command with ``--out DIR``: validated first, locked, written
atomically, sealed by a manifest.

Life of a run folder (:class:`RunFolder`)

1. :meth:`RunFolder.open`, before any computation: ``DIR`` must not be a file and must be
   creatable/writable; an existing folder holding files must be a run folder
   (``manifest.json``) of the same identity with ``--resume``, or any run folder with
   ``--overwrite`` (its listed files, temporary files and manifest are then removed first,
   so nothing of the earlier run lingers).  A folder with files that no manifest lists is
   never emptied: they are not ours to delete.
2. A lock (:func:`fcntl.flock` on ``DIR/.lock``, holding the pid) keeps a second process
   out for the whole run; the second one gets a :class:`RunFolderError` naming the
   holder's pid.
3. ``manifest.json`` is written at once with ``"completed": false`` and rewritten
   (atomically) after every file, listing each file with its size and sha256 and the run's
   identity (command, subcommand, config hash, seed, package version).  Every file is
   written to a temporary name in ``DIR`` and renamed over its final name
   (:func:`os.replace`, atomic on POSIX), so a reader sees the old or the new file, never
   half of one.
4. :meth:`RunFolder.finish` writes the last manifest: ``"completed": true`` only when the
   command finished and every file it lists exists with its checksum.

A ``kill -9`` at any point therefore leaves a folder whose manifest says
``"completed": false`` (or no manifest at all, if it struck before the run began): the
files the manifest lists are whole and verifiable (:func:`verify`), nothing else counts.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "LOCK_NAME",
    "TMP_MARK",
    "MANIFEST_NAME",
    "RESUME_EXTENDS",
    "RunFolder",
    "RunFolderError",
    "atomic_write_bytes",
    "atomic_write_text",
    "config_hash",
    "read_manifest",
    "verify",
]

MANIFEST_NAME = "manifest.json"
LOCK_NAME = ".lock"
#: Part of the name of every temporary file or folder (never listed, removed on reuse).
TMP_MARK = ".tmp-"
#: Schema version of ``manifest.json``.
MANIFEST_VERSION = 1


class RunFolderError(ValueError):
    """``--out`` cannot be used as asked (the message names the folder and the reason)."""


# --- atomic writes -------------------------------------------------------------------------
def _tmp_name(path: Path) -> Path:
    # same folder (os.replace is atomic only within one file system); keeps the suffix so
    # that writers inferring a format from it (matplotlib's savefig) still work
    return path.with_name(f".{path.stem}{TMP_MARK}{os.getpid()}-{time.monotonic_ns()}"
                          f"{path.suffix}")


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


@contextlib.contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path``; on a clean exit it is renamed over ``path``.

    The temporary file is removed when the body raises (``KeyboardInterrupt`` included),
    so an interrupted write leaves the previous ``path`` (or none) in place.
    """
    path = Path(path)
    tmp = _tmp_name(path)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"nothing was written to {tmp} (for {path})")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (temporary file + :func:`os.replace`)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def atomic_write_text(path: Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write_bytes(path, text.encode())


def sha256_of(path: Path) -> str:
    """The hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def config_hash(config: dict[str, Any]) -> str:
    """sha256 of the canonical JSON (sorted keys) of ``config``: equal configs, equal hash."""
    text = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def read_manifest(folder: Path) -> dict[str, Any] | None:
    """The manifest of ``folder`` (None when it has none or it is not valid JSON)."""
    try:
        data = json.loads((Path(folder) / MANIFEST_NAME).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def verify(folder: Path) -> dict[str, Any]:
    """Check a run folder against its manifest.

    Returns
    -------
    dict
        ``completed`` (the manifest's flag, False without a manifest), ``files`` (names
        whose size and sha256 match), ``bad`` (listed names missing or changed),
        ``unlisted`` (other files, temporary and lock files excluded).
    """
    folder = Path(folder)
    manifest = read_manifest(folder) or {}
    listed = {f["name"]: f for f in manifest.get("files", [])}
    good, bad = [], []
    for name, entry in listed.items():
        p = folder / name
        ok = p.is_file() and p.stat().st_size == entry["size"] and sha256_of(p) == entry["sha256"]
        (good if ok else bad).append(name)
    unlisted = sorted(n for n in _names(folder) if n not in listed and n != MANIFEST_NAME)
    return {"completed": bool(manifest.get("completed")) and not bad, "files": good,
            "bad": bad, "unlisted": unlisted, "identity": manifest.get("identity")}


def _names(folder: Path) -> list[str]:
    """Relative names of the files under ``folder`` (lock and temporary files left out)."""
    out = []
    for p in folder.rglob("*"):
        rel = p.relative_to(folder)
        if p.is_file() and p.name != LOCK_NAME and not any(TMP_MARK in q for q in rel.parts):
            out.append(rel.as_posix())
    return sorted(out)


#: Options of a subcommand that ``--resume`` may change because they extend the run rather
#: than redefine it: ``train --timesteps`` is the total to reach, and a training resumed
#: from its checkpoints goes on to a larger one (as rl_zoo3 continues a trained agent).
RESUME_EXTENDS: dict[str, frozenset[str]] = {"train": frozenset({"timesteps"})}


def _identity_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    extends = RESUME_EXTENDS.get(str(new.get("subcommand")), frozenset())
    o, n = old.get("config") or {}, new.get("config") or {}
    diffs = ["subcommand"] if old.get("subcommand") != new.get("subcommand") else []
    if extends and "config" in old:  # the hash of the options that define the result
        same = (config_hash({k: v for k, v in o.items() if k not in extends})
                == config_hash({k: v for k, v in n.items() if k not in extends}))
    else:
        same = old.get("config_hash") == new.get("config_hash")
    if not same:
        diffs.append("config_hash")
    fields = [k for k in sorted(set(o) | set(n)) if o.get(k) != n.get(k) and k not in extends]
    shown = [f"{k}: {o.get(k, '(absent)')!r} -> {n.get(k, '(absent)')!r}" for k in fields]
    return shown or diffs


# --- the run folder ------------------------------------------------------------------------
class RunFolder:
    """The validated, locked output folder of one run (see the module docstring).

    Parameters
    ----------
    path : Path
        The folder (``--out``).
    identity : dict
        ``command``, ``subcommand``, ``config`` (the options that define the result),
        ``seed``; :meth:`open` adds ``config_hash`` and ``version``.
    overwrite, resume : bool
        ``--overwrite`` / ``--resume`` (at most one).
    """

    def __init__(self, path: Path, identity: dict[str, Any], *, overwrite: bool = False,
                 resume: bool = False) -> None:
        if overwrite and resume:
            raise RunFolderError("--overwrite and --resume exclude each other")
        from offshore_gym import __version__

        self.path = Path(path)
        self.identity = dict(identity)
        self.identity["config_hash"] = config_hash(self.identity.get("config") or {})
        self.identity.setdefault("version", __version__)
        self.overwrite, self.resume = overwrite, resume
        self.files: dict[str, dict[str, Any]] = {}
        self.previous: dict[str, Any] | None = None
        self._lock_fd: int | None = None
        self._created = False
        self.started = time.time()

    # --- opening -------------------------------------------------------------------------
    def open(self) -> RunFolder:
        """Validate, lock and initialise the folder (before any computation).

        Raises
        ------
        RunFolderError
            When ``path`` is a file, cannot be created or written, is locked by another
            process (its pid named), holds another run's files without ``--overwrite`` or
            ``--resume``, or (``--resume``) a run of another identity (the differences
            named).
        """
        p = self.path
        if p.exists() and not p.is_dir():
            raise RunFolderError(f"--out {p} is a file, not a folder")
        parent = next((q for q in (p, *p.parents) if q.exists()), Path("."))
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise RunFolderError(f"--out {p}: {parent} is not a writable folder")
        self._created = not p.exists()
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunFolderError(f"--out {p} cannot be created: {exc.strerror}") from None
        try:
            self._lock()
            self._check_contents()
            self._write_manifest(completed=False)
        except BaseException:
            self.close()
            if self._created:
                shutil.rmtree(p, ignore_errors=True)
            raise
        return self

    def _lock(self) -> None:
        lock = self.path / LOCK_NAME
        for _ in range(3):
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 64, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise RunFolderError(f"--out {self.path} is in use by another offshore-gym "
                                     f"process (pid {holder}); wait for it or choose another "
                                     "folder") from None
            # the holder may have removed the lock file between our open and flock: then
            # we locked an orphan inode; try again on the current file
            try:
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except FileNotFoundError:
                same = False
            if same:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                self._lock_fd = fd
                return
            os.close(fd)
        raise RunFolderError(f"--out {self.path}: could not take the lock {lock}")

    def _check_contents(self) -> None:
        names = _names(self.path)
        if not names:
            return
        old = read_manifest(self.path)
        if old is None:
            raise RunFolderError(
                f"--out {self.path} already holds files that are not an offshore-gym run "
                f"({', '.join(names[:3])}{', ...' if len(names) > 3 else ''}); choose an "
                "empty or new folder")
        self.previous = old
        if self.resume:
            diffs = _identity_differences(old.get("identity") or {}, self.identity)
            if diffs:
                raise RunFolderError(f"--resume: --out {self.path} holds a run of another "
                                     f"configuration ({'; '.join(diffs)})")
            self.files = {f["name"]: f for f in old.get("files", [])
                          if (self.path / f["name"]).is_file()}
            return
        if not self.overwrite:
            state = "a completed" if old.get("completed") else "an incomplete"
            raise RunFolderError(f"--out {self.path} holds {state} earlier run "
                                 f"({(old.get('identity') or {}).get('command', '?')}); pass "
                                 "--overwrite to replace it or --resume to continue it")
        listed = {f["name"] for f in old.get("files", [])}
        foreign = [n for n in names if n not in listed and n != MANIFEST_NAME]
        if foreign and not old.get("completed"):
            # a killed run wrote these before listing them: they are its leftovers
            foreign = [n for n in foreign if not _written_by(old, self.path / n)]
        if foreign:
            raise RunFolderError(f"--overwrite: --out {self.path} also holds files no manifest "
                                 f"lists ({', '.join(foreign[:3])}); remove them yourself")
        for n in names:
            (self.path / n).unlink(missing_ok=True)
        for p in sorted(self.path.rglob("*"), reverse=True):
            if TMP_MARK in p.name:
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
            elif p.is_dir() and not any(p.iterdir()):
                p.rmdir()

    # --- writing -------------------------------------------------------------------------
    def _write_manifest(self, completed: bool, **extra: Any) -> None:
        manifest = {
            "manifest_version": MANIFEST_VERSION,
            "completed": completed,
            "identity": self.identity,
            "started": self.started,
            "updated": time.time(),
            "files": sorted(self.files.values(), key=lambda f: f["name"]),
            **extra,
        }
        atomic_write_text(self.path / MANIFEST_NAME,
                          json.dumps(manifest, indent=2, default=str) + "\n")

    def record(self, path: Path) -> Path:
        """List an existing file of the folder in the manifest (size, sha256)."""
        path = Path(path)
        name = path.resolve().relative_to(self.path.resolve()).as_posix()
        self.files[name] = {"name": name, "size": path.stat().st_size,
                            "sha256": sha256_of(path)}
        self._write_manifest(completed=False)
        return path

    @contextlib.contextmanager
    def writing(self, name: str) -> Iterator[Path]:
        """A temporary path to write file ``name`` to; renamed into place and listed on a
        clean exit (see :func:`atomic_path`)."""
        final = self.path / name
        final.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(final) as tmp:
            yield tmp
        self.record(final)

    def write_text(self, name: str, text: str) -> Path:
        """Write and list a text file atomically."""
        with self.writing(name) as tmp:
            tmp.write_text(text)
        return self.path / name

    def finish(self, completed: bool, **extra: Any) -> dict[str, Any]:
        """Write the last manifest and release the lock.

        Files the command wrote into the folder without :meth:`writing` (a library that
        saves by itself) are listed too: the folder held nothing unlisted when the run
        began.  ``completed`` is kept only when every listed file checks out.
        """
        for n in _names(self.path):
            if n != MANIFEST_NAME and n not in self.files:
                self.files[n] = {"name": n, "size": (self.path / n).stat().st_size,
                                 "sha256": sha256_of(self.path / n)}
        ok = all((self.path / f["name"]).is_file() for f in self.files.values())
        self._write_manifest(completed=bool(completed and ok), finished=time.time(), **extra)
        self.close()
        return read_manifest(self.path) or {}

    def close(self) -> None:
        """Release the lock (the lock file is removed while still held)."""
        if self._lock_fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path / LOCK_NAME)
        os.close(self._lock_fd)
        self._lock_fd = None


def _written_by(manifest: dict[str, Any], path: Path) -> bool:
    """Whether ``path`` was modified after the (incomplete) run of ``manifest`` began."""
    try:
        return path.stat().st_mtime >= float(manifest.get("started", float("inf"))) - 1.0
    except OSError:
        return False
