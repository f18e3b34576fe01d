"""The shipped sample bags (``bags/``), and how they are made (``bcg sample-bags``).

* ``bags/representative`` — one subject, 150 s at 500 Hz: a 65 ml ejection at 72 bpm into
  the arterial tree (PWDB baseline at an aortic PWV of 9.5 m/s, the mean of the older
  cohort; resistance and compliance fitted for 118/64 mmHg at the root), typical
  beat-to-beat variability and breathing; P0 from the tree's input impedance, P1 and P2
  propagated along the aorta.
* ``bags/cohort`` — 20 subjects (``/subject_01`` ... ``/subject_20``), 25 s each at
  250 Hz, drawn from :data:`bcg_nodes.core.cohort.OLDER_CARDIAC_SURGERY` with seed 2019.

Pressure only (Pa, 50-sample chunks): the model and the analysis run on them. Everything
is seeded, so the command rebuilds the same bags.
"""

from __future__ import annotations

import os
from pathlib import Path

import bcg_msgs_py as bm
from bcg_nodes.bags import write_pressure
from bcg_nodes.core.arteries import ArterialParams
from bcg_nodes.core.cohort import generate_cohort
from bcg_nodes.core.propagation import EjectionFlow
from bcg_nodes.core.schedule import Variability
from bcg_nodes.core.subject import Subject, simulate
from bcg_nodes.core.units import mmhg_to_pa

__all__ = [
    'REPRESENTATIVE_SUBJECT',
    'shared_record',
    'write_cohort_bag',
    'write_representative_bag',
]

REPRESENTATIVE_SUBJECT = Subject(
    heart_rate_bpm=72.0,
    sbp=mmhg_to_pa(118.0),
    dbp=mmhg_to_pa(64.0),
    flow=EjectionFlow(stroke_volume=65e-6),
    arteries=ArterialParams(aortic_pwv=9.5),
)
SEED = 2019


def write_representative_bag(
    path: Path, *, duration: float = 150.0, fs: float = 500.0, overwrite: bool = True
) -> Path:
    """Write the one-subject BP bag."""
    waves = simulate(
        REPRESENTATIVE_SUBJECT,
        fs,
        duration,
        first_onset=0.3,
        variability=Variability.typical(),
        rng=SEED,
    )
    with bm.BagWriter(path, overwrite=overwrite) as writer:
        write_pressure(writer, waves.p0, waves.p1, waves.p2, fs, frame_id='representative')
    return path


def write_cohort_bag(
    path: Path, *, n: int = 20, duration: float = 25.0, fs: float = 250.0, overwrite: bool = True
) -> Path:
    """Write the cohort BP bag, one namespace per subject."""
    subjects = generate_cohort(n, rng=SEED)
    with bm.BagWriter(path, overwrite=overwrite) as writer:
        for i, subject in enumerate(subjects, start=1):
            waves = simulate(
                subject,
                fs,
                duration,
                first_onset=0.3,
                variability=Variability.typical(),
                rng=SEED + i,
            )
            write_pressure(writer, waves.p0, waves.p1, waves.p2, fs, namespace=f'subject_{i:02d}')
    return path


def shared_record(name: str = '3975656_0015') -> Path | None:
    """The real MIMIC-III recording shipped with the project (``tests/data/physionet/NAME``).

    Looked up in ``$LIMB_BCG_SHARED`` (a directory holding ``data/physionet/``, for records
    of your own), then in the copy under ``tests/data``. Returns the record path without
    extension, or None.
    """
    repo = Path(__file__).resolve().parents[1]
    roots = [os.environ.get('LIMB_BCG_SHARED', ''), str(repo / 'tests')]
    for root in filter(None, roots):
        record = Path(root) / 'data' / 'physionet' / name
        if record.with_suffix('.hea').is_file():
            return record
    return None
