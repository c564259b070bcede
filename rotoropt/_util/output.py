"""Output files that never lose work: checked before the work starts, written atomically.

:func:`output_file` and :func:`output_directory` check a destination before a long run
(so a bad path fails in milliseconds, not after the tuning); :func:`atomic_write` and
:func:`atomic_write_many` write to a temporary file in the destination's folder and
``os.replace`` it, so a failed write leaves neither a half-written file nor a stray
temporary one, and an existing file is either kept whole or replaced whole.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Collection, Sequence
from pathlib import Path

__all__ = [
    "FIGURE_SUFFIXES",
    "atomic_write",
    "atomic_write_many",
    "atomic_write_text",
    "figure_format",
    "output_directory",
    "output_file",
    "replace_into",
    "study_folder",
]

#: File suffixes matplotlib's Agg-based canvases write without extra packages.
FIGURE_SUFFIXES = (".png", ".pdf", ".svg", ".svgz", ".eps", ".ps", ".jpg", ".jpeg", ".webp")

Writer = Callable[[Path], object]


def _existing_ancestor(path: Path, what: str) -> Path:
    """The nearest folder of ``path`` that exists; refuse when a file sits in the way."""
    for parent in path.absolute().parents:
        if parent.exists():
            if not parent.is_dir():
                raise NotADirectoryError(
                    f"{what} {str(path)!r}: {str(parent)!r} is a file, not a folder"
                )
            return parent
    raise FileNotFoundError(f"{what} {str(path)!r}: no existing folder above it")


def _probe_writable(folder: Path, path: Path, what: str) -> None:
    # Creating a file is the only honest test: os.access says yes to root on a read-only mount.
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".rotoropt-probe-"):
            pass
    except OSError as error:
        raise PermissionError(
            f"{what} {str(path)!r}: cannot create files in {str(folder)!r} "
            f"({error.strerror or error})"
        ) from None


def output_file(
    path: str | Path, *, what: str = "output file", suffixes: Collection[str] | None = None
) -> Path:
    """Check that ``path`` can be written as a file; returns it as a :class:`Path`.

    Missing parent folders are allowed (they are created on writing) as long as the
    nearest existing one is a writable folder.

    Raises
    ------
    ValueError
        An empty path, or a suffix not in ``suffixes``.
    OSError
        ``IsADirectoryError`` for an existing folder, ``NotADirectoryError`` when a file
        sits where a folder is needed, ``PermissionError`` for a folder that cannot be
        written.
    """
    text = os.fspath(path) if isinstance(path, str | os.PathLike) else None
    if not text or not str(text).strip():
        raise ValueError(f"{what} = {path!r}: give the path of a file")
    result = Path(text)
    if result.is_dir() or str(text).endswith(("/", os.sep)):
        raise IsADirectoryError(
            f"{what} {str(text)!r} is a folder; give a file name such as "
            f"{str(result / ('out' + (sorted(suffixes)[0] if suffixes else '.txt')))!r}"
        )
    if suffixes is not None and result.suffix.lower() not in suffixes:
        raise ValueError(
            f"{what} {str(text)!r}: the suffix {result.suffix or '(none)'!r} is not one of "
            f"{', '.join(sorted(suffixes))}"
        )
    folder = result.parent if result.parent.is_dir() else _existing_ancestor(result, what)
    _probe_writable(folder, result, what)
    return result


def output_directory(path: str | Path, *, what: str = "output folder") -> Path:
    """Check that ``path`` is, or can be created as, a writable folder."""
    text = os.fspath(path) if isinstance(path, str | os.PathLike) else None
    if not text or not str(text).strip():
        raise ValueError(f"{what} = {path!r}: give the path of a folder")
    result = Path(text)
    if result.exists() and not result.is_dir():
        raise NotADirectoryError(f"{what} {str(text)!r} exists and is a file, not a folder")
    folder = result if result.is_dir() else _existing_ancestor(result, what)
    _probe_writable(folder, result, what)
    return result


def figure_format(path: str | Path) -> str:
    """The matplotlib format named by ``path``'s suffix (checked against FIGURE_SUFFIXES)."""
    suffix = Path(path).suffix.lower()
    if suffix not in FIGURE_SUFFIXES:
        raise ValueError(
            f"figure {str(path)!r}: the suffix {suffix or '(none)'!r} is not a figure format; "
            f"use one of {', '.join(FIGURE_SUFFIXES)}"
        )
    return suffix[1:]


def _mode() -> int:
    # mkstemp makes 0600 files; give the finished file the mode an ordinary open() would.
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_many(items: Sequence[tuple[str | Path, Writer]]) -> tuple[Path, ...]:
    """Write several files all or nothing: ``writer(temporary_path)`` for each, then rename.

    Each temporary file sits in its destination's folder (created if missing) with the
    destination's suffix, so writers that infer a format from the name still work. If a
    writer fails, every temporary file is removed and no destination is touched.
    """
    pending: list[tuple[Path, Path]] = []
    try:
        for path, writer in items:
            path = Path(path)
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(
                dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix
            )
            os.close(fd)
            temporary = Path(name)
            pending.append((temporary, path))
            writer(temporary)
            os.chmod(temporary, _mode())
        for temporary, path in pending:
            os.replace(temporary, path)
    except BaseException:
        for temporary, _ in pending:
            temporary.unlink(missing_ok=True)
        raise
    return tuple(path for _, path in pending)


def atomic_write(path: str | Path, writer: Writer) -> Path:
    """Write one file atomically (see :func:`atomic_write_many`)."""
    return atomic_write_many([(path, writer)])[0]


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda temporary: temporary.write_text(text, encoding="utf-8"))


def replace_into(folder: Path, build: Callable[[Path], Sequence[str]]) -> tuple[Path, ...]:
    """Build files in a temporary folder inside ``folder``, then move them all into it.

    ``build(temporary_folder)`` writes the files and returns their names. On failure the
    temporary folder is removed and ``folder`` keeps what it had.
    """
    folder.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=folder, prefix=".rotoropt-staging-"))
    try:
        names = build(staging)
        for name in names:
            os.chmod(staging / name, _mode())
        for name in names:
            os.replace(staging / name, folder / name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return tuple(folder / name for name in names)


def study_folder(out: str | Path | None, full: bool, short: str) -> Path:
    """Where a study writes: ``out`` if given, ``docs`` with ``--full``, else ``./short``.

    Only the full setting (or an explicit ``--out docs``) writes the published pages, so a
    quick run never overwrites them. The folder is checked before the study starts.
    """
    folder = Path(out) if out is not None else Path("docs" if full else short)
    return output_directory(folder, what="--out")
