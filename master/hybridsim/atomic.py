"""Writing files so that a crash never leaves a half-written one: write a temporary file in
the same folder, then rename it over the target (atomic on POSIX file systems)."""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from typing import IO, Iterator, Sequence

from hybridsim.errors import ConfigurationError

__all__ = ["atomic_open", "atomic_path", "check_target", "temporary_beside"]


def _umask() -> int:
    mask = os.umask(0o022)  # reading the umask means setting it: put it straight back
    os.umask(mask)
    return mask


def temporary_beside(path: Path) -> tuple[int, Path]:
    """A new file in path's folder, to be renamed onto path: (descriptor, its path)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix or ".tmp",
                               dir=path.parent)
    os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600; a file written normally follows
                                       # the umask
    return fd, Path(tmp)


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a temporary path next to `path`; renamed onto `path` if the block succeeds."""
    path = Path(path)
    fd, tmp = temporary_beside(path)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "w", **kwargs: object) -> Iterator[IO]:
    """Like open(path, mode) for writing, but atomic."""
    with atomic_path(path) as tmp, open(tmp, mode, **kwargs) as f:  # type: ignore[call-overload]
        yield f


def check_target(path: str | Path, setting: str, formats: Sequence[str]) -> Path:
    """Refuses, before any work, a file that could not be written: an unknown format
    (extension), a folder, a parent that is not a folder or not writable. `setting`: what
    the file is for (a ConfigurationError's setting, e.g. 'output')."""
    path = Path(path)
    if path.is_dir():
        raise ConfigurationError(f"{path} is a folder; give a file name", setting)
    suffix = path.suffix.lower()
    if suffix not in formats:
        raise ConfigurationError(f"{path}: unknown format '{suffix}' (use one of "
                                 f"{', '.join(formats)})", setting)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=path.parent)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise ConfigurationError(f"{path}: cannot write in {path.parent} "
                                 f"({e.strerror or e})", setting) from None
    return path
