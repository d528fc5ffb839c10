"""The manifest of a sweep folder, ``sweep.json``: writing it, and refusing a mismatch.

The manifest records the parameters a sweep ran with, so that running the same command
again resumes it and a different command cannot mix its runs into the same folder.
Reading a sweep folder (:func:`granflow.readers.sweep_paths`, :func:`granflow.open_sweep`)
belongs to the readers, which also own the file name, :data:`granflow.readers.SWEEP_MANIFEST`.
"""

from __future__ import annotations

import json
import pathlib

from granflow.errors import SweepError

from ._plan import RunSpec

__all__ = ["FORMAT", "VERSION", "check_manifest", "manifest_of", "write_manifest"]

FORMAT = "granflow.sweep"
VERSION = 1

# parameters that change what a run file holds: a resumed sweep must repeat them
_SAME = ("scene", "settle", "duration", "snapshot_every", "settle_snapshot_every", "dt")


def manifest_of(chains: list[list[RunSpec]]) -> dict:
    """The manifest of a planned sweep (JSON-ready)."""
    first = chains[0][0]
    return {
        "format": FORMAT,
        "version": VERSION,
        "rpm": [s.rpm for s in chains[0]],
        "seeds": [c[0].seed for c in chains],
        "scene": first.scene,
        "settle": first.settle,
        "duration": first.duration,
        "snapshot_every": first.snapshot_every,
        "settle_snapshot_every": first.settle_snapshot_every,
        "dt": first.dt,
    }


def check_manifest(path: pathlib.Path, new: dict) -> None:
    """Refuse to resume the sweep at ``path`` with other parameters or other slow speeds.

    Parameters
    ----------
    path : pathlib.Path
        The manifest of the folder (nothing to check when it does not exist).
    new : dict
        The manifest the new sweep would write (:func:`manifest_of`).

    Raises
    ------
    SweepError
        When a parameter of :data:`_SAME` differs, or the speeds differ below the fastest
        speed the two have in common.
    """
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    diff = [k for k in _SAME if old.get(k) != new.get(k)]
    if diff:
        detail = ", ".join(f"{k}: {old.get(k)!r} there, {new.get(k)!r} now" for k in diff)
        raise SweepError(
            f"{path.parent} holds a sweep with other parameters ({detail}); resume it with "
            "the same parameters, or write the new sweep to another folder (-o)"
        )
    # each speed starts from the next slower one: the chains must agree on their common
    # speeds, so a new list may only extend (or shorten) the old one at the fast end
    old_rpm, new_rpm = list(old.get("rpm", [])), list(new.get("rpm", []))
    n = min(len(old_rpm), len(new_rpm))
    if old_rpm[:n] != new_rpm[:n]:
        raise SweepError(
            f"{path.parent} holds a sweep of {old_rpm} rpm; {new_rpm} rpm would change the "
            "starting state of runs already there (each speed starts from the next slower "
            "one). Add speeds only above the fastest, or use another folder (-o)"
        )


def write_manifest(out_dir: pathlib.Path, chains: list[list[RunSpec]]) -> pathlib.Path:
    """Check the folder's manifest against ``chains`` and write the new one; its path.

    Raises
    ------
    SweepError
        As :func:`check_manifest`; nothing is written then.
    """
    # the readers own the file name: they find the manifest of a folder they open
    from granflow.readers import SWEEP_MANIFEST

    path = out_dir / SWEEP_MANIFEST
    manifest = manifest_of(chains)
    check_manifest(path, manifest)
    path.write_text(json.dumps(manifest, indent=2))
    return path
