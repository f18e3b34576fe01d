"""``bcg fit BAG --free c14,c5,k5``: body parameters calibrated to one person's measured BCG.

The bag holds the person's aortic BP (``/bp/aortic``, PressureChunk: P0, P1, P2) and measured
BCG (``/measured/scale_displacement`` and/or ``/measured/wrist_acceleration``, SignalChunk,
:mod:`bcg_msgs_py.measured`) on one sample grid, as ``bcg import`` or ``bcg simulate
--measured-like`` leave it (read by :func:`bcg_nodes.cli.compare.read_recording`).

:func:`fit_inputs` prepares the two sides of the fit:

* the beats: the feet of P0 with the pressure-beat quality rules
  (:func:`bcg_nodes.core.beats.segment_beats`: Zong et al. 2003 onsets, Sun et al. 2006
  checks); a beat is used when it is valid and its window (``PRE_S`` before the foot to
  ``POST_FRACTION`` of the median beat after it) lies inside the record and touches no flagged
  span (the recording's: movement, stream gaps; the pressure's);
* the model side: the typical beat of the BP,
  :func:`bcg_nodes.core.averaging.representative_waves` over the feet (the paper's
  representative beat, Yousefian et al., Scientific Reports 9, 2019);
* the measured side: the gated ensemble of the used beats on the BP foot
  (:func:`bcg_nodes.core.ensemble.whole_ensemble`, reference ``'bp_onset'``: the model's
  onset), as :class:`bcg_nodes.core.fit.MeasuredEnsemble` (the beats kept for
  ``--identifiability bootstrap``).

:func:`bcg_nodes.core.fit.fit_body` fits (waveform or the paper's eq. 4, bounded, with
profile-likelihood or bootstrap intervals). The table prints per free parameter its start,
the fitted value, the ratio to Table 1, the 95 % interval and whether the data identify it
(and why), the on-bound warnings, the residual per signal (% of the ensemble's RMS) and the
beats used; ``--json`` the :class:`~bcg_nodes.core.fit.FitResult` (SI) with the beats counted;
``--png`` the overlay (:func:`bcg_nodes.plots.plot_fit`).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import bcg_msgs_py as bm
from bcg_nodes.cli.common import EXIT_OK, Subparsers, bag_options, command, param_option

if TYPE_CHECKING:
    import numpy as np

    from bcg_nodes.core.aortic_waves import AorticWaves
    from bcg_nodes.core.fit import FitResult, MeasuredEnsemble
    from bcg_nodes.core.spans import FlaggedSpan

__all__ = ['MIN_BEATS', 'POST_FRACTION', 'PRE_S', 'FitInputs', 'fit_inputs', 'register']

PRE_S = 0.1
"""Ensemble window before the BP foot, s."""
POST_FRACTION = 0.8
"""Ensemble window after the foot, as a fraction of the median beat duration."""
MIN_BEATS = 5
"""Fewest used beats a fit accepts: an ensemble of fewer is one noisy beat, not a person's."""

_METHODS = ('profile', 'bootstrap', 'none')
_FORMS = ('waveform', 'paper')


def register(sub: Subparsers) -> None:
    """Add ``fit``."""
    p = command(
        sub,
        'fit',
        _fit,
        "calibrate body parameters to a person's measured ensemble BCG, using the BP of the "
        'same recording for the model; which parameters the data identify, the residual',
    )
    bag_options(p)
    p.add_argument(
        '--free',
        action='append',
        default=[],
        metavar='NAMES',
        help='body parameters to fit, comma-separated (repeatable; default c14,c5,k5)',
    )
    p.add_argument(
        '--form',
        choices=_FORMS,
        default='waveform',
        help="cost: 'waveform' (the whole ensemble waveform, default) or 'paper' (eq. 4 on "
        'the four wave-to-wave amplitudes)',
    )
    p.add_argument(
        '--identifiability',
        choices=_METHODS,
        default='profile',
        help='intervals: profile likelihood (default), bootstrap over the beats, or none',
    )
    param_option(p)
    p.add_argument('--json', action='store_true', help='the fit result as one JSON object (SI)')
    p.add_argument(
        '--png',
        metavar='FILE',
        help='overlay: measured ensemble mean ± SD against the fitted and the Table 1 model',
    )
    p.add_argument('--overwrite', action='store_true', help='replace an existing --png FILE')


@dataclass(frozen=True)
class FitInputs:
    """The two sides of a fit and how the beats were chosen.

    Attributes
    ----------
    typical : AorticWaves
        The representative beat of the BP (periodic, P0's foot at sample 0), Pa.
    measured : MeasuredEnsemble
        The measured ensemble on the BP foot (m, m/s^2).
    references : ndarray of int
        Sample index (from the record's first sample) of each used beat's foot.
    n_beats, n_valid : int
        Beats found in the BP, and of them valid by the pressure rules.
    excluded : dict of str to int
        Valid beats not used, by reason.
    """

    typical: AorticWaves
    measured: MeasuredEnsemble
    references: np.ndarray
    n_beats: int
    n_valid: int
    excluded: dict[str, int]

    def counts(self) -> dict[str, Any]:
        """The beats counted, JSON-ready."""
        return {
            'found': self.n_beats,
            'valid': self.n_valid,
            'used': int(self.references.size),
            'excluded': dict(self.excluded),
        }


def fit_inputs(
    fs: float,
    pressure: tuple[np.ndarray, np.ndarray, np.ndarray],
    measured: dict[str, np.ndarray],
    spans: list[FlaggedSpan],
    *,
    keep_beats: bool = False,
) -> FitInputs:
    """The typical BP beat and the measured ensemble of one recording (module notes).

    Parameters
    ----------
    fs : float
        Hz, of every array.
    pressure : (p0, p1, p2)
        Aortic pressures, Pa, shape (n,).
    measured : dict
        ``'scale'`` (m) and/or ``'wrist'`` (m/s^2), shape (n,), on the same grid.
    spans : list of FlaggedSpan
        The recording's flagged spans (sample indices of the arrays).
    keep_beats : bool
        Keep the beats in the ensemble (for the bootstrap).

    Raises:
        InputError: fewer than two beats in the BP, or fewer than :data:`MIN_BEATS` beats
            usable (the message counts the ones left out, by reason).
    """
    import numpy as np

    from bcg_nodes.core.aortic_waves import AorticWaves
    from bcg_nodes.core.averaging import aligned_beats, representative_waves
    from bcg_nodes.core.beats import segment_beats
    from bcg_nodes.core.ensemble import whole_ensemble
    from bcg_nodes.core.errors import InputError
    from bcg_nodes.core.fit import MeasuredEnsemble

    p0, p1, p2 = pressure
    n = p0.size
    beats, bp_spans = segment_beats(p0, fs)
    if len(beats) < 2:
        raise InputError(
            f'{len(beats)} beat(s) found in the BP ({n} samples at {fs:g} Hz): the fit needs '
            f'at least {MIN_BEATS} valid beats'
        )
    valid = [b for b in beats if b.valid]
    period = float(np.median([b.duration_s for b in (valid or beats)]))
    pre, post = round(PRE_S * fs), max(2, round(POST_FRACTION * period * fs))
    flagged = [*spans, *bp_spans]
    excluded: dict[str, int] = {}
    refs = []
    for b in valid:
        on = b.onset.sample_index
        a, z = on - pre, on + post
        reason = ''
        if a < 0 or z > n:
            reason = 'window outside the record'
        else:
            hit = next((s for s in flagged if s.start < z and s.stop > a), None)
            if hit is not None:
                reason = f'flagged: {hit.reason}'
        if reason:
            excluded[reason] = excluded.get(reason, 0) + 1
        else:
            refs.append(on)
    invalid = len(beats) - len(valid)

    def too_few(used: int) -> InputError:
        why = [f'{invalid} invalid by the pressure rules'] if invalid else []
        why += [f'{k} {v}' for k, v in excluded.items()]
        return InputError(
            f'too few valid beats for a fit: {used} usable of {len(beats)} found '
            f'({"; ".join(why) or "none left out"}); the fit needs at least {MIN_BEATS}'
        )

    if len(refs) < MIN_BEATS:
        raise too_few(len(refs))
    ens = whole_ensemble(fs, refs, measured, pre / fs, post / fs, 'bp_onset')
    used = np.asarray(refs, dtype=np.int64)[list(ens.beat_indices)]
    if used.size < len(refs):
        excluded['non-finite measured samples'] = len(refs) - used.size
    if used.size < MIN_BEATS:
        raise too_few(int(used.size))
    if keep_beats:
        names = [k for k in ('scale', 'wrist') if k in measured]
        w, _ = aligned_beats(np.stack([measured[k] for k in names]), used, pre, post)
        ensemble = MeasuredEnsemble.from_beats(
            fs, n_before=pre, **{k: w[i] for i, k in enumerate(names)}
        )
    else:
        ensemble = MeasuredEnsemble.from_ensemble(ens, fs)
    onsets = np.array([b.onset.index for b in beats]) / fs
    typical = representative_waves(AorticWaves(fs, p0, p1, p2, onset_times=onsets))
    return FitInputs(typical, ensemble, used, len(beats), len(valid), excluded)


def _free(given: list[str]) -> tuple[str, ...]:
    """``--free`` values (comma-separated, repeatable) -> the names, checked."""
    from bcg_nodes.core.calibration import DEFAULT_FREE, check_free
    from bcg_nodes.core.errors import ParameterError

    names = [n.strip() for g in given for n in g.split(',') if n.strip()]
    try:
        return check_free(names or DEFAULT_FREE)
    except ParameterError as e:
        raise ParameterError(f'--free: {e}') from None


def _check_bag(bag: Path, namespace: str) -> None:
    """The one-line refusals of a bag without BP or without a measured BCG."""
    from bcg_msgs_py.bag import held_listing
    from bcg_nodes.core.errors import InputError
    from bcg_nodes.topics import MEASURED_SCALE, MEASURED_WRIST, PRESSURE, namespaced

    held = sorted({(t.topic, t.msgtype) for t in bm.bag_info(bag).topics})
    listing = held_listing(held) or 'no topics'
    bp = namespaced(namespace, PRESSURE)
    if (bp, bm.PRESSURE_CHUNK) not in held:
        raise InputError(
            f'the fit needs the BP of the same recording ({bp}); {bag} holds: {listing}'
        )
    bcg = [namespaced(namespace, t) for t in (MEASURED_SCALE, MEASURED_WRIST)]
    if not any((t, bm.SIGNAL_CHUNK) in held for t in bcg):
        raise InputError(
            f'the fit needs a measured BCG ({" or ".join(bcg)}); {bag} holds: {listing}'
        )


def _fit(args: argparse.Namespace) -> int:
    from bcg_nodes.cli.common import model_params
    from bcg_nodes.cli.compare import read_recording
    from bcg_nodes.core.fit import fit_body

    if args.png:
        bm.check_file_output(args.png, [args.bag], overwrite=args.overwrite)
    free = _free(args.free)
    params = model_params(args.param)
    _check_bag(args.bag, args.namespace)
    data = read_recording(args.bag, args.namespace)
    fs = data['fs']
    inputs = fit_inputs(
        fs,
        data['pressure'],
        data['measured'],
        data['spans'],
        keep_beats=args.identifiability == 'bootstrap',
    )
    say = sys.stderr if args.json else sys.stdout
    result = fit_body(
        inputs.typical,
        inputs.measured,
        free=free,
        params=params.body,
        form=args.form,
        identifiability=args.identifiability,
        aorta=params.aorta,
        progress=lambda line: print(line, file=sys.stderr),
    )
    if args.json:
        from bcg_nodes.runtime import to_json

        out = result.as_dict()
        out['bag'] = str(args.bag)
        out['namespace'] = args.namespace
        out['sample_rate'] = fs
        out['n_beats'] = int(inputs.measured.n_beats)
        out['beats'] = inputs.counts()
        out['table1'] = {n: _table1(n) for n in free}
        print(to_json(out))
    else:
        print_table(args.bag, data['topics'], result, inputs)
    if args.png:
        from bcg_nodes.plots import plot_fit

        table1 = _table1_waveforms(data, inputs, params)
        png = plot_fit(
            result,
            inputs.measured,
            table1,
            args.png,
            subject=args.namespace.strip('/'),
            bag=args.bag,
        )
        print(f'wrote {png}', file=say)
    return EXIT_OK


def _table1(name: str) -> float:
    from bcg_nodes.core.body import BodyParams

    return float(getattr(BodyParams(), name))


def _table1_waveforms(data: dict[str, Any], inputs: FitInputs, params: Any) -> dict[str, Any]:
    """The Table 1 model's ensemble on the used beats, per signal (m, m/s^2): the model run
    on the recording's BP (:func:`bcg_nodes.core.pipeline.run_model`, the aorta as given),
    gated as the measured ensemble; beats in the model's first settling seconds left out."""
    import numpy as np

    from bcg_nodes.core.body import BodyParams
    from bcg_nodes.core.compare import SETTLE_S
    from bcg_nodes.core.ensemble import whole_ensemble
    from bcg_nodes.core.pipeline import ModelParams, run_model

    fs = data['fs']
    sim = run_model(*data['pressure'], fs, ModelParams(BodyParams(), params.aorta))
    m = inputs.measured
    refs = inputs.references[inputs.references >= SETTLE_S * fs]
    if refs.size == 0:
        refs = inputs.references
    signals = {'scale': sim.scale_displacement, 'wrist': sim.wrist_acceleration}
    pre, post = m.n_before / fs, (m.n_samples - m.n_before) / fs
    ens = whole_ensemble(fs, refs, {k: signals[k] for k in m.signals}, pre, post, 'bp_onset')
    return {k: np.asarray(ens.mean[k]) for k in m.signals}


def print_table(bag: Path, topics: list[str], result: FitResult, inputs: FitInputs) -> None:
    """The fit as text: beats, per parameter start -> fit, ratio to Table 1, interval and
    identifiability with its reason; on-bound warnings, residual per signal (%), notes."""
    c = inputs.counts()
    print(
        f'bag: {bag}  (the model on the BP against the measured {", ".join(topics)}, '
        f'{inputs.measured.sample_rate:g} Hz)'
    )
    left = '; '.join(f'{v} {k}' for k, v in c['excluded'].items())
    print(
        f'beats: {c["used"]} in the ensemble of {c["found"]} found ({c["valid"]} valid'
        + (f'; left out: {left}' if left else '')
        + ')'
    )
    print(
        f'fit: {result.form}, {"+".join(result.signals)}, weighting {result.weighting}, '
        f'{result.n_evaluations} model evaluations, {result.message or "done"}'
    )
    conf = f'{100 * result.confidence:g} %'
    head = f'  {"param":<6} {"start":>11} {"fitted":>11} {"x Table 1":>10} {conf + " interval":>25}'
    print(head + f'  {"identifiable"}')
    for name in result.free:
        start, fitted = getattr(result.start, name), getattr(result.params, name)
        ident = result.identifiability.get(name)
        interval = (
            f'[{ident["ci_low"]:.4g}, {ident["ci_high"]:.4g}]'
            if ident and math.isfinite(ident['ci_low']) and math.isfinite(ident['ci_high'])
            else '-'
        )
        verdict = (
            ('yes' if ident['identifiable'] else 'no') + f': {ident["reason"]}' if ident else '-'
        )
        print(
            f'  {name:<6} {start:>11.5g} {fitted:>11.5g} {fitted / _table1(name):>10.3f} '
            f'{interval:>25}  {verdict}'
        )
    for name in result.on_bound:
        lo, hi = result.bounds[name]
        print(
            f'warning: {name} ended on its bound ({getattr(result.params, name):.5g}; bounds '
            f'{lo:.5g} to {hi:.5g}): the data do not pin it inside them'
        )
    res = ', '.join(
        f'{k} {100 * v:.1f} %'
        + (f' (ensemble SE {100 * result.noise[k]:.1f} %)' if k in result.noise else '')
        for k, v in result.residual.items()
    )
    print(f'residual (relative RMS): {res}; shift {1e3 * result.shift:+.2f} ms')
    print(f'n beats: {inputs.measured.n_beats}')
    for note in result.notes:
        print(f'note: {note}')
