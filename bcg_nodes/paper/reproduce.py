"""``bcg paper``: every analysis of the paper in its order, written to a directory.

:func:`run` makes the study (:func:`bcg_nodes.paper.study.make_study`), runs the analyses
of :mod:`bcg_nodes.paper.analyses` with progress lines ``[i/N_STEPS]`` on stderr, and
writes ``results.json`` (every number), ``report.md`` (:mod:`bcg_nodes.paper.report`) and
the PNG figures into the output directory. The BP is generated (the paper's patients are
not public), so the figures are expected to match in kind and order of magnitude, not to
the digit.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bcg_nodes.core.pipeline import ModelParams
from bcg_nodes.paper.analyses import (
    beat_figures,
    calibration,
    decomposition,
    physiology,
    presence,
    pwv_ppa,
    sensitivity,
    table2,
    table3,
    time_domain,
)
from bcg_nodes.paper.report import report
from bcg_nodes.paper.study import TARGET_DIASTOLIC_MMHG, TARGET_MEAN_MMHG, make_study
from bcg_nodes.runtime import to_json

__all__ = ['N_STEPS', 'run']

#: Analyses run by :func:`run` (progress shows ``[i/N_STEPS]``).
N_STEPS = 10


def run(
    out: str | Path,
    *,
    n_subjects: int = 20,
    duration: float = 30.0,
    fs: float = 500.0,
    seed: int = 2019,
    target_mean_mmhg: float | None = TARGET_MEAN_MMHG,
    target_diastolic_mmhg: float | None = TARGET_DIASTOLIC_MMHG,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run every analysis and write ``report.md``, ``results.json`` and the PNGs into ``out``.

    The BP is standardised to ``target_mean_mmhg`` / ``target_diastolic_mmhg`` (group
    representative P0; defaults and their source in
    :func:`~bcg_nodes.paper.study.make_study`) before any analysis.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda m: print(m, file=sys.stderr, flush=True))
    t0 = time.monotonic()
    say(
        f'[0/{N_STEPS}] generating and standardising the BP cohort: {n_subjects} subjects, '
        f'{duration:g} s at {fs:g} Hz'
    )
    study = make_study(
        n_subjects,
        fs=fs,
        duration=duration,
        seed=seed,
        target_mean_mmhg=target_mean_mmhg,
        target_diastolic_mmhg=target_diastolic_mmhg,
    )
    results: dict[str, Any] = {
        'bp_source': {
            'kind': 'generated',
            'cohort': 'bcg_nodes.core.cohort.OLDER_CARDIAC_SURGERY',
            'model': (
                'ejection flow into a linear 1-D arterial tree (Pulse Wave Database '
                'baseline geometry, Womersley friction, viscoelastic walls, Windkessel '
                'beds; bcg_nodes.core.arteries): P0 from its input impedance, P1 (end of '
                'the arch) and P2 (iliac bifurcation) propagated from P0'
            ),
            'subjects': n_subjects,
            'duration_s': duration,
            'sample_rate_hz': fs,
            'seed': seed,
            'representative_period_s': study.representative.duration,
            'representative_delays_ms': (
                None
                if study.representative.delays is None
                else [d * 1e3 for d in study.representative.delays]
            ),
        },
        'standardisation': study.standardisation_info,
    }
    steps: list[tuple[str, Callable[[], dict[str, Any]]]] = [
        ('physiology', lambda: physiology(study, out)),
        ('presence', lambda: presence(study, out)),
        ('sensitivity', lambda: sensitivity(study, out)),
        ('time_domain', lambda: time_domain(study, out)),
        ('calibration', lambda: calibration(study, out)),
    ]
    for i, (name, step) in enumerate(steps, 1):
        say(f'[{i}/{N_STEPS}] {name} ({time.monotonic() - t0:.0f} s)')
        results[name] = step()
    calibrated = results['calibration'].pop('_params')
    cal_params = ModelParams(calibrated, study.params.aorta)
    for i, (name, step) in enumerate(
        [
            ('table2', lambda: table2(study, out, calibrated)),
            ('beat_figures', lambda: beat_figures(study, out, cal_params)),
            ('decomposition', lambda: decomposition(study, out, cal_params)),
            ('pwv_ppa', lambda: pwv_ppa(study, out, cal_params)),
            ('table3', lambda: table3(study, out, cal_params)),
        ],
        len(steps) + 1,
    ):
        say(f'[{i}/{N_STEPS}] {name} ({time.monotonic() - t0:.0f} s)')
        results[name] = step()
    results['figures'] = {
        'physiology': results['physiology']['figure'],
        'sensitivity': results['sensitivity']['figure'],
        'time_domain': results['time_domain']['figure'],
        'calibration': results['calibration']['figure'],
        'table2': results['table2']['figure'],
        'fig2_pressures_force': results['beat_figures']['fig2'],
        'fig3_limb_bcg': results['beat_figures']['fig3'],
        'decomposition': results['decomposition']['figure'],
        'pwv_ppa': results['pwv_ppa']['figure'],
    }
    results['parameters'] = {
        'body_table1': study.params.body.as_dict(),
        'body_calibrated': calibrated.as_dict(),
        'aorta': {
            'area_ascending_m2': study.params.aorta.area_ascending,
            'area_descending_m2': study.params.aorta.area_descending,
        },
    }
    results['runtime_s'] = time.monotonic() - t0
    (out / 'results.json').write_text(to_json(results, indent=1), encoding='utf-8')
    (out / 'report.md').write_text(report(results), encoding='utf-8')
    say(f'done in {results["runtime_s"]:.0f} s: {out / "report.md"}')
    return results
