"""Issue 14 row 11: report on a 0-frame file, or into a read-only or full folder: one line
on stderr, exit 2, nothing half-written."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import granflow as gf

from .helpers import env, write_file, writer


def _report(*args):
    return subprocess.run(
        [sys.executable, "-m", "granflow.cli", "report", *map(str, args), "-q"],
        capture_output=True,
        text=True,
        env=env(),
        timeout=300,
    )


def test_report_of_a_zero_frame_file(tmp_path):
    path = tmp_path / "empty.h5"
    w = writer(path)
    w._file["parameters"].attrs.update({"drum_radius": 0.01, "period": 0.01})
    w.close()
    with gf.open(path) as ds:  # granflow.open notes it
        assert ds.sizes["time"] == 0
        assert "no committed frame" in str(ds.attrs)
    out = tmp_path / "rep"
    done = _report(path, "-o", out)
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "no frame to report on" in done.stderr
    assert done.stdout == ""
    assert not out.exists()


@pytest.mark.skipif(
    os.geteuid() == 0 if hasattr(os, "geteuid") else True,
    reason="root writes into read-only folders",
)
def test_report_into_a_read_only_folder(tmp_path):
    path = tmp_path / "run.h5"
    write_file(path, frames=3)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        done = _report(path, "-o", ro / "rep")
    finally:
        ro.chmod(0o700)
    assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
    assert "cannot create the report folder" in done.stderr
    assert not (ro / "rep").exists()


@pytest.mark.skipif(
    not hasattr(os, "geteuid") or os.geteuid() != 0, reason="mounting a full tmpfs needs root"
)
def test_report_into_a_full_folder(tmp_path):
    path = tmp_path / "run.h5"
    write_file(path, frames=3)
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8k", "tmpfs", str(mnt)]).returncode:
        pytest.skip("cannot mount a tmpfs")
    try:
        done = _report(path, "-o", mnt / "rep")
        assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
        assert "cannot write the report" in done.stderr
        assert not (mnt / "rep").exists()
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
