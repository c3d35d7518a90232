# SPDX-FileCopyrightText: navprop_ros contributors
# SPDX-License-Identifier: Apache-2.0
"""Where the tools write: output directories under ``--out``, never outside it."""

from pathlib import Path

from navprop_ros.errors import OutputPathError

__all__ = ['output_dirs', 'safe_output_dir']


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


def output_dirs(out: Path, bags: list[Path]) -> list[Path]:
    """Return the output directory of each bag: ``out`` itself for one bag."""
    if len(bags) == 1:
        return [safe_output_dir(out)]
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
    return [safe_output_dir(out, name) for name in names]
