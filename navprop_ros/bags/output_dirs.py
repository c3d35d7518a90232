# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where the tools write: output directories under ``--out``, never outside it.

One rule for every tool that writes (``navprop-replay``, ``navprop-tune``,
``navprop-simulate``, ``navprop-outages``, ``navprop-allan``,
``navprop-demo``): an output that exists and is not empty (a directory with
entries, a file with bytes) is refused, an
:class:`~navprop_ros.errors.OutputPathError` (exit status 2), unless the
tool was given ``--overwrite`` (:func:`check_overwrite`). Even then no
output is written through a symbolic link, and a directory is removed only
when it is a rosbag2 directory (:func:`remove_bag_dir`).
"""

import shutil
from collections.abc import Iterable
from pathlib import Path

from navprop_ros.errors import OutputPathError

__all__ = ['output_dirs', 'safe_output_dir', 'check_overwrite', 'claim_output_dir',
           'claim_output_file', 'remove_bag_dir', 'OVERWRITE_HELP', 'BAG_PARAMS_NAME']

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


def _check_links(out: Path, names: Iterable[str]) -> None:
    """Refuse an output entry of ``out`` that is a symbolic link (never written through)."""
    for name in names:
        if (out / name).is_symlink():
            raise OutputPathError(f'{out / name}: a symbolic link; an output is never written '
                                  f'through one: remove it or name another --out')


def claim_output_dir(out: Path, *, overwrite: bool, names: Iterable[str] = (),
                     name: str | None = None) -> Path:
    """Return the output directory ``out`` (or ``out/name``) once the rules allow writing it.

    Parameters
    ----------
    out : Path
        ``--out``.
    overwrite : bool
        ``--overwrite`` was given.
    names : iterable of str
        The entries the tool writes in it: none may be a symbolic link.
    name : str, optional
        A subdirectory of ``out`` (one per bag).

    Raises
    ------
    OutputPathError
        A path with ``..``, a path through a file, an existing non-empty
        directory without ``overwrite``, an output that is a symbolic link.
    """
    target = safe_output_dir(out, name)
    _check_links(target, names)
    check_overwrite(target, overwrite=overwrite)
    return target


def claim_output_file(path: Path, *, overwrite: bool, option: str = '--out') -> Path:
    """Return the output file ``path`` once the rules allow writing it.

    Raises
    ------
    OutputPathError
        A path with ``..``, a directory or a symbolic link, or an existing
        non-empty file without ``overwrite``.
    """
    path = Path(path)
    if '..' in path.parts:
        raise OutputPathError(f'{option} {path}: a path with .. is refused')
    if path.is_symlink() or path.is_dir():
        what = 'symbolic link' if path.is_symlink() else 'directory'
        raise OutputPathError(f'{option} {path}: a {what}; name a file to write')
    check_overwrite(path, overwrite=overwrite, option=option)
    return path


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


def output_dirs(out: Path, bags: list[Path], *, overwrite: bool,
                names: Iterable[str] = ()) -> list[Path]:
    """Return the output directory of each bag: ``out`` itself for one bag.

    Each is held to :func:`claim_output_dir` (``overwrite``: ``--overwrite``;
    ``names``: the entries written in each).
    """
    names = tuple(names)
    if len(bags) == 1:
        return [claim_output_dir(out, overwrite=overwrite, names=names)]
    return [claim_output_dir(out, overwrite=overwrite, names=names, name=name)
            for name in _bag_names(bags)]
