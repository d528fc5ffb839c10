"""MDAnalysis's own reader test suite (MDAnalysisTests' MultiframeReaderTest) on GranflowReader.

The reference trajectory is written by granflow's writer in BaseReference's shape: 5 beads,
5 frames, frame i holds positions ``2**i * arange(15).reshape(5, 3)`` at time i (s). The
file ends in ``.granflow`` so that ``MDAnalysis.Universe(path)`` picks granflow's parser and
reader by extension, as the suite's timeseries tests expect.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from granflow.h5md import TrajectoryWriter
from granflow.readers import GranflowReader

base = pytest.importorskip(
    "MDAnalysisTests.coordinates.base",
    reason="MDAnalysisTests (the `test` extra) is not installed",
)

N_ATOMS, N_FRAMES = 5, 5
VELOCITY = np.arange(3 * N_ATOMS, dtype=float).reshape(N_ATOMS, 3) / 10.0  # [m s-1]
FORCE = -np.arange(3 * N_ATOMS, dtype=float).reshape(N_ATOMS, 3)  # [N]


def _write(path):
    first = np.arange(3 * N_ATOMS, dtype=float).reshape(N_ATOMS, 3)
    with TrajectoryWriter(
        path,
        radius=np.full(N_ATOMS, 0.1),
        mass=np.full(N_ATOMS, 1.0),
        species=np.zeros(N_ATOMS, int),
        scene_json=json.dumps({"kind": "conformance"}),
        parameters={"dt": 0.01},
        period=None,
        box_edges=None,
        angular_velocity=False,
    ) as w:
        for i in range(N_FRAMES):
            pairs = np.array([[0, 1]]) if i % 2 else np.empty((0, 2), int)
            w.append(
                100 * i,
                float(i),
                position=2**i * first,
                velocity=VELOCITY,
                force=FORCE,
                pairs=pairs,
                pair_force=np.ones((len(pairs), 3)),
                pair_branch=np.ones((len(pairs), 3)),
                wall_bead=[],
                wall_id=[],
                wall_force=np.zeros((0, 3)),
                wall_branch=np.zeros((0, 3)),
                observables=dict(
                    kinetic_energy=1.0,
                    contact_count=len(pairs),
                    wall_contact_count=0,
                    head=0.0,
                    shoulder=np.nan,
                    centre_of_mass=np.zeros(3),
                ),
            )
    return str(path)


class GranflowReference(base.BaseReference):
    """BaseReference's trajectory, with granflow's velocities, forces and open box."""

    def __init__(self, path):
        super().__init__()
        self.trajectory = self.topology = path
        self.reader = GranflowReader
        self.ext = "granflow"
        # a scene without a period or drum has an open box: MDAnalysis gets no dimensions
        self.dimensions = self.dimensions_second_frame = None
        self.volume = 0
        for ts in (self.first_frame, self.second_frame, self.last_frame, self.jump_to_frame):
            ts.has_velocities = ts.has_forces = True
            ts.velocities, ts.forces = VELOCITY, FORCE


@pytest.fixture(scope="module")
def trajectory(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("conformance") / "reference.granflow")


class TestGranflowReaderConformance(base.MultiframeReaderTest):
    @pytest.fixture()
    @staticmethod
    def ref(trajectory):
        return GranflowReference(trajectory)

    def test_get_writer_1(self):
        pytest.skip("granflow has no MDAnalysis writer: granflow.simulate writes trajectories")

    def test_get_writer_2(self):
        pytest.skip("granflow has no MDAnalysis writer: granflow.simulate writes trajectories")

    def test_contacts_ride_along(self, ref, reader):
        """granflow's additions survive MDAnalysis's frame machinery (auxiliaries added)."""
        for ts in reader:
            assert ts.data["step"] == 100 * ts.frame
            assert ts.data["contacts"].n_pairs == ts.frame % 2
