"""Writing result files so that a failure never leaves a half-written one."""
from __future__ import annotations

import os
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so writers pick the format); rename it to ``path``
    when the block succeeds, delete it when it fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


@contextmanager
def atomic_directory(path: str | Path) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; rename it to ``path`` (which must not exist) when the block
    succeeds, so that the folder appears with all its files or not at all; delete it when the block fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    shutil.rmtree(temporary, ignore_errors=True)
    temporary.mkdir()
    try:
        yield temporary
        os.rename(temporary, path)
    finally:
        shutil.rmtree(temporary, ignore_errors=True)


def write_atomically(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through :func:`atomic_path`."""
    with atomic_path(path) as temporary:
        temporary.write_text(text)


def save_atomically(save: Callable[[Path], object], path: str | Path, suffix: str = ".zip") -> Path:
    """Call ``save(temporary)`` (e.g. an SB3 ``model.save``) and rename the result to ``path``; a path without a
    suffix gets ``suffix``, as SB3 adds ``.zip``. Return the final path."""
    path = Path(path)
    path = path if path.suffix else path.with_suffix(suffix)
    with atomic_path(path) as temporary:
        save(temporary)
    return path


class SavedByEarlierVersion(ValueError):
    """A file that pickled classes of sb3-humanaware 0.8.0 or earlier, whose modules have moved."""


@contextmanager
def saved_by_this_version(path: str | Path) -> Iterator[None]:
    """Turn the import error of a file that pickled a class of sb3-humanaware 0.8.0 or earlier (whose modules moved in
    0.9.0) into one line that says so and what to do."""
    try:
        yield
    except ModuleNotFoundError as error:
        if not (error.name or "").startswith("sb3_humanaware."):
            raise
        raise SavedByEarlierVersion(f"{path} was saved by sb3-humanaware 0.8.0 or earlier ({error.name} moved in 0.9.0): use it "
                         "with `pip install sb3-humanaware==0.8.0`, or train it again") from None
