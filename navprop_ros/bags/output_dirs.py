# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where the tools write: output directories under ``--out``, never outside it.

One rule for every tool that writes (``navprop-replay``, ``navprop-tune``,
``navprop-simulate``, ``navprop-outages``, ``navprop-allan``,
``navprop-demo``): an output that exists and is not empty (a directory with
entries, a file with bytes) is refused, an
:class:`~navprop_ros.errors.OutputPathError` (exit status 2), unless the
tool was given ``--overwrite`` (:func:`check_overwrite`). Even then:

- no input (a bag, a parameter or scenario file) is, holds or lies inside
  an output that will be written (:func:`check_inputs`, symbolic links
  resolved): an input is never written over, replaced or deleted;
- no output is written through a symbolic link: every output file is
  written by :func:`open_output` (or :func:`write_output`), which refuses a
  link and creates a new file (``O_CREAT | O_EXCL | O_NOFOLLOW``), so
  neither a symbolic nor a hard link to a file elsewhere is written
  through; a subdirectory of ``--out`` that is a link is refused;
- a directory is removed only when it is a rosbag2 directory
  (:func:`remove_bag_dir`).

``--out`` itself is the path the user names: symbolic links in it are
followed; nothing below it is.
"""

import os
import shutil
import stat
from collections.abc import Iterable
from pathlib import Path
from typing import Any, BinaryIO, Protocol

from navprop_ros.errors import OutputPathError

__all__ = ['output_dirs', 'safe_output_dir', 'check_overwrite', 'check_inputs',
           'claim_output_dir', 'claim_output_file', 'open_output', 'write_output', 'save_figure',
           'remove_bag_dir', 'OVERWRITE_HELP', 'BAG_PARAMS_NAME']

#: the ``--overwrite`` option's help, the same in every tool
OVERWRITE_HELP = 'replace the outputs of an earlier run (an existing, non-empty --out is ' \
                 'refused without it)'
#: the files a rosbag2 directory holds (what :func:`remove_bag_dir` may remove)
_BAG_SUFFIXES = ('.mcap', '.db3', '.db3-shm', '.db3-wal', '.zstd')
#: the parameter file navprop-simulate writes in its bag's directory (part of the bag)
BAG_PARAMS_NAME = 'navprop.yaml'


def _not_empty(path: Path) -> bool:
    if path.is_symlink() or not path.exists():
        return path.is_symlink()
    if path.is_dir():
        return next(path.iterdir(), None) is not None
    return path.stat().st_size > 0


def check_overwrite(path: Path, *, overwrite: bool, option: str = '--out') -> None:
    """Refuse an existing, non-empty output ``path`` unless ``overwrite`` (the one rule).

    Raises
    ------
    OutputPathError
        ``path`` exists and is not empty (or is a symbolic link) and
        ``overwrite`` is False.
    """
    path = Path(path)
    try:
        refused = not overwrite and _not_empty(path)
    except OSError as exc:
        raise OutputPathError(f'{option} {path}: cannot be read: {exc.strerror or exc}') from None
    if refused:
        what = 'is a directory that is not empty' if path.is_dir() else 'exists'
        raise OutputPathError(f'{option} {path}: {what}; give --overwrite to replace its '
                              f'outputs, or name another {option}')


def _link_error(path: Path) -> OutputPathError:
    return OutputPathError(f'{path}: a symbolic link; an output is never written through one: '
                           f'remove it or name another --out')


def _check_links(out: Path, names: Iterable[str]) -> None:
    """Refuse an output entry of ``out`` that is a symbolic link (never written through)."""
    for name in names:
        if (out / name).is_symlink():
            raise _link_error(out / name)


def _resolved(path: Path) -> Path:
    """Return ``path`` with every symbolic link resolved (of the part that exists)."""
    try:
        return Path(path).resolve()
    except (OSError, RuntimeError) as exc:  # a link loop
        raise OutputPathError(f'{path}: cannot be resolved: {exc}') from None


def _same(a: Path, b: Path) -> bool:
    """Whether ``a`` and ``b`` (resolved) are one file: one path, or one inode."""
    if a == b:
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def check_inputs(outputs: Iterable[Path], inputs: Iterable[Path], *,
                 option: str = '--out') -> None:
    """Refuse an output that is, holds or lies inside an input (symbolic links resolved).

    An input (a bag, a parameter or scenario file) is never written over,
    replaced or deleted, with or without ``--overwrite``.

    Parameters
    ----------
    outputs : iterable of Path
        The directories or files the tool will write (``--out``).
    inputs : iterable of Path
        Everything it reads.
    option : str
        The option that names the outputs, for the message.

    Raises
    ------
    OutputPathError
        Naming the output and the input.
    """
    inputs = [Path(p) for p in inputs]
    for out in outputs:
        out_real = _resolved(out)
        for inp in inputs:
            in_real = _resolved(inp)
            if _same(in_real, out_real):
                relation = 'is'
            elif out_real in in_real.parents:
                relation = 'holds'
            elif in_real in out_real.parents:
                relation = 'is inside'
            else:
                continue
            raise OutputPathError(f'{option} {out}: {relation} the input {inp}; an input is '
                                  f'never written over, replaced or deleted (not even with '
                                  f'--overwrite): name another {option}')


def claim_output_dir(out: Path, *, overwrite: bool, inputs: Iterable[Path],
                     names: Iterable[str] = (), name: str | None = None) -> Path:
    """Return the output directory ``out`` (or ``out/name``) once the rules allow writing it.

    Parameters
    ----------
    out : Path
        ``--out``.
    overwrite : bool
        ``--overwrite`` was given.
    inputs : iterable of Path
        What the tool reads: none may be, hold or lie inside ``out``
        (:func:`check_inputs`).
    names : iterable of str
        The entries the tool writes in it: none may be a symbolic link.
    name : str, optional
        A subdirectory of ``out`` (one per bag).

    Raises
    ------
    OutputPathError
        A path with ``..``, a path through a file, an input in it, an
        existing non-empty directory without ``overwrite``, an output that
        is a symbolic link.
    """
    check_inputs([out], inputs)
    target = safe_output_dir(out, name)
    _check_links(target, names)
    check_overwrite(target, overwrite=overwrite)
    return target


def claim_output_file(path: Path, *, overwrite: bool, inputs: Iterable[Path],
                      option: str = '--out') -> Path:
    """Return the output file ``path`` once the rules allow writing it.

    ``inputs``: what the tool reads; none may be ``path`` (:func:`check_inputs`).

    Raises
    ------
    OutputPathError
        A path with ``..``, a directory or a symbolic link, an input, or an
        existing non-empty file without ``overwrite``.
    """
    path = Path(path)
    if '..' in path.parts:
        raise OutputPathError(f'{option} {path}: a path with .. is refused')
    if path.is_symlink() or path.is_dir():
        what = 'symbolic link' if path.is_symlink() else 'directory'
        raise OutputPathError(f'{option} {path}: a {what}; name a file to write')
    check_inputs([path], inputs, option=option)
    check_overwrite(path, overwrite=overwrite, option=option)
    return path


#: how :func:`open_output` opens: a new file, never through a link at the last component
_NEW_FILE = (os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, 'O_NOFOLLOW', 0)
             | getattr(os, 'O_CLOEXEC', 0))


def open_output(path: Path) -> BinaryIO:
    """Open the output file ``path`` for writing (binary): the one way outputs are written.

    A symbolic link there is refused, never written through; an earlier
    regular file is removed and a new one created (``O_CREAT | O_EXCL |
    O_NOFOLLOW``), so a hard link's other names keep their bytes too.
    Whether an earlier output may be replaced is the caller's rule
    (:func:`claim_output_dir`, :func:`claim_output_file`).

    Raises
    ------
    OutputPathError
        ``path`` is a symbolic link, a directory or another non-file, or
        cannot be written.
    """
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as exc:
        raise OutputPathError(f'{path}: cannot write: {exc.strerror or exc}') from None
    if mode is not None and stat.S_ISLNK(mode):
        raise _link_error(path)
    if mode is not None and not stat.S_ISREG(mode):
        raise OutputPathError(f'{path}: exists and is not a file; not replacing it')
    try:
        if mode is not None:
            path.unlink()
        fd = os.open(path, _NEW_FILE, 0o666)
    except FileExistsError:  # made between the check and the open: a link, perhaps
        raise OutputPathError(f'{path}: appeared while it was being written; not writing '
                              f'through it') from None
    except OSError as exc:
        if exc.errno == getattr(os, 'ELOOP', None) or path.is_symlink():
            raise _link_error(path) from None
        raise OutputPathError(f'{path}: cannot write: {exc.strerror or exc}') from None
    return os.fdopen(fd, 'wb')


def write_output(path: Path, data: str | bytes) -> None:
    """Write ``data`` (text as UTF-8) to the output file ``path`` with :func:`open_output`."""
    with open_output(path) as stream:
        stream.write(data.encode('utf-8') if isinstance(data, str) else data)


class _Figure(Protocol):
    def savefig(self, fname: Any, **kwargs: Any) -> None: ...


def save_figure(fig: _Figure, path: Path, **kwargs: Any) -> None:
    """Save a matplotlib figure to the output file ``path`` with :func:`open_output`.

    The format is the suffix's (``.png``); ``kwargs`` go to ``savefig``.
    """
    path = Path(path)
    with open_output(path) as stream:
        fig.savefig(stream, format=path.suffix.lstrip('.') or 'png', **kwargs)


def remove_bag_dir(out: Path) -> None:
    """Remove an earlier rosbag2 directory ``out`` (``--overwrite``); nothing else is removed.

    Raises
    ------
    OutputPathError
        ``out`` is a symbolic link, or holds anything but a rosbag2's
        ``metadata.yaml`` and storage files (and a simulated bag's
        :data:`BAG_PARAMS_NAME`).
    """
    out = Path(out)
    if out.is_symlink():
        raise OutputPathError(f'--out {out}: a symbolic link; not removing what it points to')
    if not out.exists():
        return
    entries = list(out.iterdir()) if out.is_dir() else [out]
    foreign = [e for e in entries if not (e.is_file() and not e.is_symlink() and (
        e.name in ('metadata.yaml', BAG_PARAMS_NAME) or e.name.endswith(_BAG_SUFFIXES)))]
    if foreign or (entries and not (out / 'metadata.yaml').is_file()):
        what = f'holds {foreign[0].name}' if foreign else 'has no metadata.yaml'
        raise OutputPathError(f'--out {out}: not a rosbag2 directory ({what}); not removing it '
                              f'even with --overwrite: name another --out')
    try:
        shutil.rmtree(out)
    except OSError as exc:
        raise OutputPathError(f'--out {out}: cannot remove it: {exc.strerror or exc}') from None


def safe_output_dir(out: Path, name: str | None = None) -> Path:
    """Return ``out`` (or ``out/name``), refusing ``..`` components that escape it."""
    out = Path(out)
    if '..' in out.parts:
        raise OutputPathError(f'--out {out}: a path with .. is refused; name the directory '
                              f'directly')
    _check_directory(out)
    if name is None:
        return out
    if (out / name).is_symlink():
        raise _link_error(out / name)
    target = (out / name).resolve()
    if out.resolve() not in target.parents:
        raise OutputPathError(f'{name}: output path escapes --out {out}')
    return out / name


def _check_directory(out: Path) -> None:
    """Refuse ``--out`` when it, or the nearest part of it that exists, is not a directory."""
    existing = next((p for p in (out, *out.parents) if p.exists() or p.is_symlink()), None)
    if existing is not None and not existing.is_dir():
        what = 'exists and is not a directory' if existing == out else \
            f'{existing} is not a directory'
        raise OutputPathError(f'--out {out}: {what}; name a directory (it is created)')


def _bag_names(bags: list[Path]) -> list[str]:
    names: list[str] = []
    for bag in bags:
        stem = Path(bag).name
        for suffix in ('.mcap', '.db3', '.bag'):
            stem = stem.removesuffix(suffix)
        stem = stem or 'bag'
        name, k = stem, 2
        while name in names:
            name, k = f'{stem}_{k}', k + 1
        names.append(name)
    return names


def output_dirs(out: Path, bags: list[Path], *, overwrite: bool, inputs: Iterable[Path],
                names: Iterable[str] = ()) -> list[Path]:
    """Return the output directory of each bag: ``out`` itself for one bag.

    Each is held to :func:`claim_output_dir` (``overwrite``: ``--overwrite``;
    ``inputs``: what is read besides ``bags``; ``names``: the entries
    written in each).
    """
    names = tuple(names)
    inputs = [*bags, *inputs]
    if len(bags) == 1:
        return [claim_output_dir(out, overwrite=overwrite, inputs=inputs, names=names)]
    return [claim_output_dir(out, overwrite=overwrite, inputs=inputs, names=names, name=name)
            for name in _bag_names(bags)]
