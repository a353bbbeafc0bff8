"""The run directory on disk: files written so that nothing is lost, and the contract.

**Files.** Every file escort writes (logs, summaries, figures, the report) goes through
:func:`write_atomic`: the content is written under a temporary name in the same folder and
renamed into place, so an interrupted write leaves the previous file (or none), never a
truncated one. Files get the usual permissions, 0666 less the process umask (not mkstemp's
0600). Used by both the simulator (``escort.sim``) and the report (``escort.viz``).

**The contract** (docs/log-format.md), kept by :class:`RunDirectory`:

- escort writes a run only into a directory that does not exist, is empty, or holds a run
  escort wrote itself (marked by the :data:`MARKER` file ``.escort-run``). Anything else
  -- a directory of the user's files, a file, the current directory -- is refused before
  anything is simulated, unless ``force=True`` (``--force``) replaces a directory;
- the directory's parent is checked writable before the first step;
- a run is written into a staging directory beside it and swapped in only when complete,
  so a run that crashes leaves the previous one untouched; a run that stopped early
  (Ctrl-C, divergence) never replaces a previous *complete* run: it is written beside it,
  as ``<name>.incomplete``;
- one run at a time per directory: a second concurrent run into it is refused at once (an
  exclusive lock on ``.<name>.lock`` beside it, released when the run ends or its process
  dies).
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from escort.errors import RunDirError

__all__ = [
    "MARKER",
    "RunDirectory",
    "dir_mode",
    "file_mode",
    "is_run_directory",
    "replace_directory",
    "save_json",
    "save_npz",
    "write_atomic",
    "write_with",
]

#: The file that marks a directory as a run escort wrote (JSON: escort version, scenario,
#: whether the run is complete).
MARKER = ".escort-run"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """Permissions of a new file: 0666 less the umask."""
    return 0o666 & ~_umask()


def dir_mode() -> int:
    """Permissions of a new directory: 0777 less the umask."""
    return 0o777 & ~_umask()


def write_with(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_path)``, then rename the temporary file to ``path``."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` (text is UTF-8) to ``path`` atomically."""
    raw = data.encode("utf-8") if isinstance(data, str) else data

    def write(tmp: Path) -> None:
        tmp.write_bytes(raw)

    write_with(path, write)


def _jsonable(value: object) -> object:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serializable: {type(value)}")


def save_json(path: Path, data: dict) -> None:
    """``data`` as indented JSON (numpy scalars and arrays as numbers and lists)."""
    write_atomic(path, json.dumps(data, indent=2, default=_jsonable) + "\n")


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """``arrays`` as an uncompressed ``.npz`` (fast to write and to memory-map)."""

    def write(tmp: Path) -> None:
        with tmp.open("wb") as fh:
            np.savez(fh, **arrays)  # type: ignore[arg-type]  # numpy's stub: ** is arrays

    write_with(path, write)


# ---- the contract ------------------------------------------------------------------------------


#: The files of every run directory; one holding all of them but no marker was written by an
#: escort from before the marker (it is a run too).
RUN_FILES = ("log.npz", "summary.json", "scene.json", "scenario.toml")


def is_run_directory(path: Path) -> bool:
    """Whether ``path`` is a directory escort wrote a run into (it holds the marker, or
    every file of a run)."""
    path = Path(path)
    return (path / MARKER).is_file() or all((path / name).is_file() for name in RUN_FILES)


def _is_complete(path: Path) -> bool:
    try:
        return bool(json.loads((path / MARKER).read_text()).get("complete", True))
    except (OSError, ValueError, AttributeError):
        return False


def _os_reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


class RunDirectory:
    """Where one run is written, under the contract of the module docstring.

    ``path`` the run directory; ``force`` replace a directory that escort did not write.
    :meth:`check` before simulating, then ``with run_dir.locked():`` around the run and
    :meth:`write` to put its files in place.
    """

    def __init__(self, path: str | os.PathLike, *, force: bool = False) -> None:
        self.path = Path(path)
        self.force = force
        self._lock_fd: int | None = None

    def __repr__(self) -> str:
        return f"RunDirectory({str(self.path)!r})"

    # ---- before the run --------------------------------------------------------------------

    def check(self) -> None:
        """Refuse, with a :class:`RunDirError` naming the directory, what the contract does
        not allow, and check that the parent is writable (creating it if needed)."""
        path = self.path
        resolved = path.resolve()
        if resolved in (Path.cwd().resolve(), *Path.cwd().resolve().parents):
            raise RunDirError(
                f"{path}: is the current directory (or holds it); give a new or empty one"
            )
        if path.is_symlink() or (path.exists() and not path.is_dir()):
            raise RunDirError(f"{path}: exists and is not a directory; give a directory")
        if path.is_dir() and not self.force and not self._replaceable():
            raise RunDirError(
                f"{path}: holds files escort did not write; give a new or empty directory, "
                "or --force to replace it"
            )
        self._check_writable()

    def _replaceable(self) -> bool:
        try:
            empty = not any(self.path.iterdir())
        except OSError as exc:
            raise RunDirError(f"{self.path}: cannot read it: {_os_reason(exc)}") from exc
        return empty or is_run_directory(self.path)

    def _check_writable(self) -> None:
        parent = self.path.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            probe = tempfile.mkdtemp(prefix=f".{self.path.name}.probe-", dir=parent)
            os.rmdir(probe)
        except OSError as exc:
            raise RunDirError(
                f"{self.path}: cannot write a run directory in {parent}: {_os_reason(exc)}"
            ) from exc

    @contextlib.contextmanager
    def locked(self) -> Iterator[RunDirectory]:
        """Hold the directory's lock for the duration of a run; a second concurrent run into
        the same directory is refused at once."""
        lock_path = self.path.parent / f".{self.path.name}.lock"
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, file_mode())
        except OSError as exc:
            raise RunDirError(f"{self.path}: cannot lock it: {_os_reason(exc)}") from exc
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise RunDirError(
                    f"{self.path}: another escort run is writing into it right now"
                ) from exc
            raise RunDirError(f"{self.path}: cannot lock it: {_os_reason(exc)}") from exc
        self._lock_fd = fd
        try:
            yield self
        finally:
            with contextlib.suppress(OSError):
                lock_path.unlink()
            os.close(fd)
            self._lock_fd = None

    # ---- after the run ---------------------------------------------------------------------

    def target(self, complete: bool) -> Path:
        """Where a run goes: the directory, or ``<name>.incomplete`` beside it when the run
        stopped early and the directory holds a complete run that must not be lost."""
        if complete or self.force or not self.path.is_dir():
            return self.path
        if is_run_directory(self.path) and _is_complete(self.path):
            return self.path.with_name(f"{self.path.name}.incomplete")
        return self.path

    def _refuse_if_taken(self, target: Path, staging: Path) -> None:
        """Files appeared in ``target`` during the run: keep the new run beside it."""
        if self.force or not target.is_dir():
            return
        if not any(target.iterdir()) or is_run_directory(target):
            return
        kept = Path(tempfile.mkdtemp(prefix=f"{target.name}.new-", dir=target.parent))
        kept.rmdir()
        staging.rename(kept)
        raise RunDirError(
            f"{target}: files escort did not write appeared in it during the run; "
            f"the run is in {kept}"
        )

    def write(
        self, fill: Callable[[Path], None], *, complete: bool, marker: dict | None = None
    ) -> Path:
        """Write a run: ``fill(staging)`` writes its files into a staging directory beside
        the target, the marker is added, and the staging directory is swapped in. Returns
        the directory written (see :meth:`target`)."""
        target = self.target(complete)
        try:
            staging = Path(tempfile.mkdtemp(prefix=f".{target.name}.staging-", dir=target.parent))
            staging.chmod(dir_mode())
        except OSError as exc:
            raise RunDirError(f"{target}: cannot write it: {_os_reason(exc)}") from exc
        try:
            fill(staging)
            save_json(staging / MARKER, {**(marker or {}), "complete": bool(complete)})
            self._refuse_if_taken(target, staging)
            self._swap(staging, target)
        except OSError as exc:
            shutil.rmtree(staging, ignore_errors=True)
            raise RunDirError(f"{target}: cannot write it: {_os_reason(exc)}") from exc
        except BaseException:
            shutil.rmtree(staging, ignore_errors=True)
            raise
        return target

    @staticmethod
    def _swap(staging: Path, target: Path) -> None:
        replace_directory(staging, target)


def replace_directory(new: Path, target: Path) -> None:
    """Put the directory ``new`` in the place of ``target`` (which may not exist), the old
    content removed only once the new one is in place; if the swap fails, the old one is put
    back."""
    if not target.exists():
        new.rename(target)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old-", dir=target.parent))
    old.rmdir()
    target.rename(old)
    try:
        new.rename(target)
    except BaseException:
        old.rename(target)
        raise
    shutil.rmtree(old, ignore_errors=True)
