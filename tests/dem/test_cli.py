"""``granflow simulate``: argument handling (with a recording fake engine) and end to end."""

from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from granflow.cli import main
from granflow.dem import _cli
from granflow.h5md import TrajectoryWriter


class FakeScene:
    """Records how the CLI built it; to_file/from_json round-trip through JSON."""

    def __init__(self, how, **kw):
        self.how, self.kw = how, kw

    @classmethod
    def drum(cls, **kw):
        return cls("drum", **kw)

    @classmethod
    def from_file(cls, path):
        return cls("file", path=str(path))

    @classmethod
    def from_run(cls, path, frame=-1, **changes):
        return cls("run", path=str(path), frame=frame, **changes)

    @classmethod
    def from_json(cls, text):
        d = json.loads(text)
        return cls("json", stored_as=d.pop("how"), **d)

    def replace(self, **changes):
        return FakeScene(self.how, **{**self.kw, **changes})

    def to_file(self, path):
        pathlib.Path(path).write_text(json.dumps({"how": self.how, **self.kw}))
        return pathlib.Path(path)

    def to_json(self):
        return json.dumps({"how": self.how, **self.kw})

    def __repr__(self):
        return f"FakeScene({self.how})"


def _write_run(path, scene, frames=2):
    with TrajectoryWriter(
        path,
        radius=[1e-3],
        mass=[1e-5],
        species=[0],
        scene_json=scene.to_json(),
        parameters={},
        period=None,
        box_edges=None,
        angular_velocity=False,
        overwrite=True,
    ) as w:
        for k in range(frames):
            w.append(
                k,
                1e-3 * k,
                position=np.zeros((1, 3)),
                velocity=np.zeros((1, 3)),
                force=np.zeros((1, 3)),
                pairs=np.zeros((0, 2), int),
                pair_force=np.zeros((0, 3)),
                pair_branch=np.zeros((0, 3)),
                wall_bead=[],
                wall_id=[],
                wall_force=np.zeros((0, 3)),
                wall_branch=np.zeros((0, 3)),
                observables=dict(
                    kinetic_energy=0.0,
                    contact_count=0,
                    wall_contact_count=0,
                    head=0.0,
                    shoulder=np.nan,
                    centre_of_mass=np.zeros(3),
                ),
            )
            w.write_checkpoint({"step": k})


@pytest.fixture
def fake(monkeypatch):
    calls = []

    def simulate(
        scene,
        path,
        duration=1.0,
        dt=None,
        snapshot_every=10_000,
        *,
        resume=False,
        progress=True,
        threads=None,
        skin=None,
        compression=None,
        sort_beads=True,
    ):
        calls.append(
            dict(
                scene=scene,
                path=pathlib.Path(path),
                duration=duration,
                dt=dt,
                snapshot_every=snapshot_every,
                resume=resume,
                progress=progress,
                threads=threads,
                skin=skin,
                compression=compression,
                sort_beads=sort_beads,
            )
        )
        if not resume:
            _write_run(path, scene, frames=3)
        return None

    monkeypatch.setattr(_cli, "_api", lambda: (FakeScene, simulate))
    return calls


def test_drum_flags_reach_scene_drum_and_simulate(tmp_path, fake, capsys):
    out = tmp_path / "run.h5"
    rc = main(
        [
            "simulate",
            "--rpm",
            "35",
            "--drum-diameter",
            "0.15",
            "--bead-diameter",
            "0.003",
            "--fill",
            "0.4",
            "--drum-length",
            "0.012",
            "--seed",
            "7",
            "--duration",
            "0.5",
            "--dt",
            "1e-6",
            "--snapshot-every",
            "500",
            "--threads",
            "2",
            "--no-progress",
            "--skin",
            "2e-4",
            "--sort-beads",
            "start",
            "--compression",
            "lzf",
            "-o",
            str(out),
        ]
    )
    assert rc == 0
    (call,) = fake
    assert call["scene"].how == "drum"
    assert call["scene"].kw == dict(
        rpm=35.0, drum_diameter=0.15, bead_diameter=0.003, fill=0.4, drum_length=0.012, seed=7
    )
    assert (call["duration"], call["dt"], call["snapshot_every"], call["threads"]) == (
        0.5,
        1e-6,
        500,
        2,
    )
    assert call["progress"] is False and call["resume"] is False and call["path"] == out
    assert (call["skin"], call["compression"]) == (2e-4, "lzf")
    assert call["sort_beads"] == "start"
    assert f"wrote {out.resolve()} (3 snapshots" in capsys.readouterr().out


def test_defaults_leave_the_engine_defaults(tmp_path, fake):
    assert main(["simulate", "-o", str(tmp_path / "run.h5")]) == 0
    (call,) = fake
    assert call["scene"].kw == {}
    assert (call["duration"], call["dt"], call["snapshot_every"], call["threads"]) == (
        1.0,
        None,
        10_000,
        None,
    )
    assert call["progress"] is True


def test_scene_file_and_speed_changes(tmp_path, fake):
    scene = tmp_path / "scene.toml"
    scene.write_text("[drum_scene]\nrpm = 35\n")
    assert main(["simulate", str(scene), "--rpm", "42", "-o", str(tmp_path / "run.h5")]) == 0
    assert fake[0]["scene"].how == "file"
    assert fake[0]["scene"].kw == dict(path=str(scene), rpm=42.0)


def test_from_run_with_rpm_and_frame(tmp_path, fake):
    earlier = tmp_path / "rpm28.h5"
    _write_run(earlier, FakeScene("drum", rpm=28))
    assert (
        main(
            [
                "simulate",
                "--from-run",
                str(earlier),
                "--frame",
                "1",
                "--rpm",
                "35",
                "--no-tension",
                "-o",
                str(tmp_path / "rpm35.h5"),
            ]
        )
        == 0
    )
    assert fake[0]["scene"].kw == dict(path=str(earlier), frame=1, rpm=35.0, no_tension=True)


def test_resume_continues_the_file_in_place(tmp_path, fake, capsys):
    run = tmp_path / "run.h5"
    _write_run(run, FakeScene("drum", rpm=21.0))
    assert main(["simulate", "--resume", str(run), "--duration", "2", "--threads", "1"]) == 0
    (call,) = fake
    assert call["resume"] is True and call["path"] == run and call["duration"] == 2.0
    assert call["scene"] is None and call["threads"] == 1  # the engine uses the file's scene
    assert str(run.resolve()) in capsys.readouterr().out


def test_resume_without_duration_uses_the_recorded_one(tmp_path, fake, capsys):
    import h5py

    run = tmp_path / "run.h5"
    _write_run(run, FakeScene("drum"))
    assert main(["simulate", "--resume", str(run)]) == 2
    assert (
        "does not record the duration it was started with; say how long" in capsys.readouterr().err
    )
    with h5py.File(run, "r+") as f:
        f["parameters"].attrs["duration"] = 0.75
    assert main(["simulate", "--resume", str(run)]) == 0
    assert fake[0]["duration"] == 0.75


def test_write_scene_stops_before_simulating(tmp_path, fake, capsys):
    target = tmp_path / "scene.json"
    assert main(["simulate", "--fill", "0.3", "--write-scene", str(target)]) == 0
    assert fake == []
    assert json.loads(target.read_text()) == {"how": "drum", "fill": 0.3}
    assert f"to {target}" in capsys.readouterr().out


def test_overwrite(tmp_path, fake, capsys):
    out = tmp_path / "run.h5"
    out.write_text("old")
    assert main(["simulate", "-o", str(out)]) == 2
    assert "run.h5: already exists; add --overwrite" in capsys.readouterr().err
    assert fake == []
    assert main(["simulate", "--overwrite", "-o", str(out)]) == 0
    assert len(fake) == 1


@pytest.mark.parametrize(
    "argv, message",
    [
        ([], "give the output file: -o OUT.h5"),
        (["{tmp}/nope.toml", "-o", "{tmp}/r.h5"], "nope.toml: scene file not found"),
        (
            ["--from-run", "{tmp}/nope.h5", "-o", "{tmp}/r.h5"],
            "nope.h5: run file not found (--from-run)",
        ),
        (["--resume", "{tmp}/nope.h5"], "nope.h5: no such run to resume"),
        (
            ["--resume", "{run}", "--rpm", "40"],
            "--rpm cannot change them (start a new run with --from-run",
        ),
        (["--resume", "{run}", "--dt", "1e-6"], "--dt cannot change them"),
        (["--resume", "{run}", "--skin", "1e-4"], "--skin cannot change them"),
        (["--resume", "{run}", "--sort-beads", "never"], "--sort-beads cannot change them"),
        (["--resume", "{run}", "-o", "{tmp}/other.h5"], "--resume writes into"),
        (
            ["--resume", "{run}", "--from-run", "{run}"],
            "give one of a scene file, --from-run or --resume",
        ),
        (
            ["--from-run", "{run}", "--fill", "0.3", "-o", "{tmp}/r.h5"],
            "--fill cannot change the beads of the --from-run",
        ),
        (["--frame", "3", "-o", "{tmp}/r.h5"], "--frame selects a frame of --from-run"),
        (["-o", "{tmp}"], "is a directory; give a file name"),
        (["-o", "{tmp}/no/such/dir/r.h5"], "folder does not exist"),
        (["--from-run", "{run}", "-o", "{run}", "--overwrite"], "would overwrite its own input"),
    ],
)
def test_user_errors_are_one_line_and_exit_2(tmp_path, fake, capsys, argv, message):
    run = tmp_path / "run.h5"
    _write_run(run, FakeScene("drum"))
    argv = [a.format(tmp=tmp_path, run=run) for a in argv]
    assert main(["simulate", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("granflow simulate: error: ") and err.count("\n") == 1
    assert message in err
    assert "Traceback" not in err
    assert fake == []


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--fill", "1.5"], "argument --fill: expected a fraction in (0, 1), got '1.5'"),
        (["--rpm", "fast"], "argument --rpm: expected a number, got 'fast'"),
        (["--snapshot-every", "0"], "argument --snapshot-every: expected a value > 0, got '0'"),
        (["--threads", "1.5"], "argument --threads: expected an integer, got '1.5'"),
        (["--dt", "nan"], "argument --dt: expected a finite number, got 'nan'"),
        (["--bead-diameter=-3e-3"], "argument --bead-diameter: expected a value > 0"),
    ],
)
def test_bad_values_are_refused_by_the_parser(fake, capsys, argv, message):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", *argv, "-o", "x.h5"])
    assert exc.value.code == 2
    assert message in capsys.readouterr().err


def test_engine_errors_are_one_line(tmp_path, monkeypatch, capsys):
    class Refusing(FakeScene):
        @classmethod
        def drum(cls, **kw):
            raise ValueError("fill must be in (0, 1) (fraction of the drum volume); got 0.99\nmore")

    monkeypatch.setattr(_cli, "_api", lambda: (Refusing, None))
    assert main(["simulate", "-o", str(tmp_path / "r.h5")]) == 2
    assert capsys.readouterr().err == (
        "granflow simulate: error: fill must be in (0, 1) (fraction of the drum volume); got 0.99\n"
    )


def test_interrupt_says_how_to_resume(tmp_path, monkeypatch, capsys):
    def simulate(scene, path, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(_cli, "_api", lambda: (FakeScene, simulate))
    out = tmp_path / "r.h5"
    assert main(["simulate", "-o", str(out)]) == 130
    assert f"granflow simulate --resume {out}" in capsys.readouterr().err


# ------------------------------------------------------------------ end to end (real engine)
_TINY = [
    "--drum-diameter",
    "0.03",
    "--drum-length",
    "0.012",
    "--fill",
    "0.3",
    "--snapshot-every",
    "250",
    "--no-progress",
]


def _positions(path):
    import h5py

    with h5py.File(path) as f:
        return (
            f["particles/beads/position/step"][()],
            f["particles/beads/position/value"][()],
            f["particles/beads/velocity/value"][()],
        )


def test_end_to_end_simulate_then_resume_equals_one_run(tmp_path, capsys):
    """The CLI runs the engine; --resume to a longer duration equals the uninterrupted run."""
    part, whole = tmp_path / "part.h5", tmp_path / "whole.h5"
    assert main(["simulate", *_TINY, "--duration", "0.001", "-o", str(part)]) == 0
    assert f"wrote {part.resolve()} (3 snapshots" in capsys.readouterr().out
    assert main(["simulate", "--resume", str(part), "--duration", "0.002", "--no-progress"]) == 0
    assert main(["simulate", *_TINY, "--duration", "0.002", "-o", str(whole)]) == 0
    s1, x1, v1 = _positions(part)
    s2, x2, v2 = _positions(whole)
    assert s1.tolist() == s2.tolist() == [0, 250, 500, 750, 1000]
    # the same seed and the checkpointed state: the same trajectory, bit for bit
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_array_equal(v1, v2)


def test_end_to_end_scene_file_and_from_run(tmp_path, capsys):
    import h5py

    scene = tmp_path / "scene.toml"
    assert main(["simulate", *_TINY, "--rpm", "20", "--write-scene", str(scene)]) == 0
    first = tmp_path / "first.h5"
    assert (
        main(["simulate", str(scene), "--duration", "0.0005", "--no-progress", "-o", str(first)])
        == 0
    )
    second = tmp_path / "second.h5"
    assert (
        main(
            [
                "simulate",
                "--from-run",
                str(first),
                "--rpm",
                "40",
                "--duration",
                "0.0005",
                "--snapshot-every",
                "250",
                "--no-progress",
                "-o",
                str(second),
            ]
        )
        == 0
    )
    _, x1, v1 = _positions(first)
    _, x2, v2 = _positions(second)
    # the new run starts from the earlier run's last frame, at the new speed
    np.testing.assert_array_equal(x2[0], x1[-1])
    np.testing.assert_array_equal(v2[0], v1[-1])
    with h5py.File(first) as f, h5py.File(second) as g:
        assert f["parameters"].attrs["drum_rpm"] == 20 and g["parameters"].attrs["drum_rpm"] == 40


def test_end_to_end_engine_refusal_is_one_line(tmp_path, capsys):
    # a time step far above the stability limit: the engine's TimeStepError, one line
    assert main(["simulate", *_TINY, "--dt", "1e-3", "-o", str(tmp_path / "r.h5")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("granflow simulate: error: ") and err.count("\n") == 1
    assert "stability" in err


def test_end_to_end_sigkill_then_resume_equals_one_run(tmp_path):
    """Kill `granflow simulate` (SIGKILL) mid-run; `--resume` completes it, bit for bit."""
    import os
    import signal
    import subprocess
    import sys
    import time

    import h5py

    # 201 frames of 100 steps: the killer polls every 50 ms, and the whole run of these
    # ~100 beads takes well under a second after start-up (51 frames left ~0.3 s)
    args = [
        "--drum-diameter",
        "0.03",
        "--drum-length",
        "0.012",
        "--fill",
        "0.3",
        "--snapshot-every",
        "100",
        "--duration",
        "0.04",
        "--no-progress",
    ]
    part, whole = tmp_path / "part.h5", tmp_path / "whole.h5"
    proc = subprocess.Popen(
        [sys.executable, "-m", "granflow.cli", "simulate", *args, "-o", str(part)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        frames = 0
        while frames < 4 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            try:
                with h5py.File(part, "r", locking=False) as f:
                    frames = f["particles/beads/position/step"].shape[0]
            except (OSError, KeyError):
                continue
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    with h5py.File(part) as f:
        killed_at = f["particles/beads/position/step"].shape[0]
    assert 4 <= killed_at < 201, "the run must be killed mid-way for this test to mean anything"
    assert main(["simulate", "--resume", str(part), "--duration", "0.04", "--no-progress"]) == 0
    assert main(["simulate", *args, "-o", str(whole)]) == 0
    with h5py.File(part) as a, h5py.File(whole) as b:
        for name in (
            "particles/beads/position/step",
            "particles/beads/position/value",
            "particles/beads/velocity/value",
            "particles/beads/angular_velocity/value",
            "contacts/bead_bead/pairs",
            "contacts/bead_bead/force",
            "contacts/bead_wall/offset",
            "observables/kinetic_energy/value",
        ):
            np.testing.assert_array_equal(a[name][()], b[name][()], err_msg=name)
        assert a["particles/beads/position/step"].shape[0] == 201


def test_end_to_end_plain_resume_finishes_a_killed_run(tmp_path, capsys):
    """The CLI records the duration (and the command) so that a bare --resume knows the end."""
    import h5py

    from granflow.h5md import TrajectoryWriter

    run = tmp_path / "run.h5"
    assert main(["simulate", *_TINY, "--duration", "0.001", "-o", str(run)]) == 0
    with h5py.File(run) as f:
        assert f["parameters"].attrs["duration"] == 0.001
        command = f["parameters"].attrs["command"]
    assert (
        command.startswith("granflow simulate --drum-diameter 0.03")
        and "--duration 0.001" in command
    )
    # emulate a run killed after its second snapshot: frames and checkpoint of step 250
    w = TrajectoryWriter.resume(run)
    w._truncate_partial(2)
    w.close()
    with h5py.File(run, "r+") as f:
        for slot in ("granflow/checkpoint_a", "granflow/checkpoint_b"):
            if f[slot].attrs["checkpoint_step"] > 250:
                f[slot].attrs["complete"] = False
    assert main(["simulate", "--resume", str(run), "--no-progress"]) == 0
    assert "up to t = 0.001 s" in capsys.readouterr().out
    with h5py.File(run) as f:
        assert f["particles/beads/position/step"][()].tolist() == [0, 250, 500]
    # a longer --duration on resume becomes the run's recorded duration
    assert main(["simulate", "--resume", str(run), "--duration", "0.0015", "--no-progress"]) == 0
    with h5py.File(run) as f:
        assert f["parameters"].attrs["duration"] == 0.0015
        assert f["particles/beads/position/step"][()].tolist() == [0, 250, 500, 750]


def test_end_to_end_resume_past_the_end_says_so(tmp_path, capsys):
    run = tmp_path / "run.h5"
    assert main(["simulate", *_TINY, "--duration", "0.0005", "-o", str(run)]) == 0
    capsys.readouterr()
    assert main(["simulate", "--resume", str(run), "--duration", "0.0002", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "nothing to run:" in out and "already at t = 0.0005 s (step 250)" in out


def test_python_simulate_records_the_duration_for_a_bare_resume(tmp_path, capsys):
    """Runs started from Python record their duration too, so the CLI can finish them."""
    import h5py

    import granflow as gf

    run = tmp_path / "run.h5"
    scene = gf.Scene.drum(rpm=35, drum_diameter=0.03, drum_length=0.012, fill=0.3, seed=1)
    gf.simulate(scene, run, duration=0.0005, snapshot_every=125, progress=False)
    with h5py.File(run) as f:
        assert f["parameters"].attrs["duration"] == 0.0005
    gf.simulate(None, run, duration=0.00075, resume=True, progress=False)
    with h5py.File(run) as f:
        assert f["parameters"].attrs["duration"] == 0.00075
        assert f["particles/beads/position/step"][()].tolist() == [0, 125, 250, 375]
    assert main(["simulate", "--resume", str(run), "--no-progress"]) == 0
    assert "up to t = 0.00075 s" in capsys.readouterr().out
