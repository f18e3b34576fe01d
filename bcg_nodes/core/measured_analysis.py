"""The I/J/K (scale) and J/K/L (wrist) wave analysis of *measured* beats, timed from a reference.

A measured recording seldom has the aortic pressure whose foot times the model's beats
(:mod:`bcg_nodes.core.analysis`). Its beats are timed from whatever reference it has: the
foot of a BP wave (``'bp_onset'``), the ECG R peak (``'ecg_r'``) or the BCG J peak itself
(``'bcg_j'``). The references are given as plain data (:class:`BeatReference`, a stream
sample index each, from any detector); a beat runs from one reference to the next. The waves
are found by the model's own detector, :func:`bcg_nodes.core.waves.detect_waves` (one
detector, parameterised by a :class:`~bcg_nodes.core.waves.SignalSpec`), with windows placed
for the reference kind (:func:`default_specs`) and a *search start* that may lie before the
reference (:func:`search_offsets`: the J reference has I before it). Wave times
(``time_after_onset``) are seconds after the **reference**, so they may be negative (scale I
before a J reference). The beat's ``onset_sample_index`` is the reference's index,
``onset_time`` = index / rate, ``duration`` the time to the next reference.

Default windows (s), from the model's own timing and the literature:

* The model's waves after the aortic foot (:func:`bcg_nodes.core.subject.simulate`, a 70 bpm
  subject with ``Variability.typical()``, 60 s at 500 Hz, the default body; means over the
  beats, 50-100 bpm within 2 ms except scale K, 174-182 ms): scale I / J / K at 32 / 98 /
  174 ms, wrist J / K / L at 56 / 116 / 181 ms. On its average beat the scale signal has a
  second, deeper valley than I about 340 ms after the foot, and the wrist signal's next
  peak after J is L; a window that reaches them picks them instead.
* ``'bp_onset'``: the model's windows (:data:`bcg_nodes.core.waves.SIGNALS`), search from
  the reference: the same waves as the model's analysis.
* ``'ecg_r'``: the aortic foot follows the R peak by the pre-ejection period, PEP, about
  60-110 ms at rest (the electromechanical delay plus isovolumic contraction; ECG R to BCG J
  is about 200-300 ms, Inan et al., "Ballistocardiography and seismocardiography: a review
  of recent advances", IEEE J Biomed Health Inform 19(5):1414-1427, 2015). The windows of
  the first wave are the model's, shifted by a PEP of 50-130 ms (the range with margin) and
  cut before the next wave of the same polarity at the shortest PEP: scale I valley
  0.05-0.20 s after R (I at PEP + 32 ms = 82-162 ms; scale K, the next valley, at PEP +
  174 ms >= 224 ms), wrist J peak 0.06-0.21 s after R (J at PEP + 56 ms = 106-186 ms; L
  at >= 231 ms). The later waves keep the model's windows after the wave before.
* ``'bcg_j'``: the J reference may come from the scale or from the wrist signal (a
  recording often has one sensor; the J-peak detector runs on the one it has), and the
  model's wrist J leads its scale J by 42 ms. The search starts before the reference so J
  comes out at the reference: scale, from 0.12 s before it, I valley 0-0.11 s (I is the
  deepest valley within 0.12-0.01 s before the reference: 66 ms before a scale J, 24 ms
  before a wrist J), then J and K in the model's windows after it (scale J is found at
  the reference when the reference is the scale J); wrist, from 0.09 s before it, J peak
  0-0.13 s (0.09 s before to 0.04 s after the reference: the wrist J at 0 for a wrist
  reference, at -42 ms for a scale reference; the wrist L, the next peak, is 125 ms after
  the wrist J), then K and L as in the model.

A beat is invalid (``valid = False``, the reasons joined by ``'; '``) when its reference is
invalid, it is longer than ``max_beat_s``, it touches a flagged span
(:meth:`MeasuredAnalyzer.add_spans`), a signal has a gap in it (a jump of the chunks'
``first_sample_index``; samples are never filled in), the signal's stream starts after the
beat begins, or a signal has non-finite samples in it. Signals that are not measured, and
the force (never measured), get a :class:`~bcg_nodes.core.waves.SignalResult` whose waves
are all missing with the reason ``'not measured'``.

Streaming: :class:`MeasuredAnalyzer` buffers each signal by stream index (the same indexed
buffer as the model's analysis), so signals and references may arrive interleaved in any
order and in any chunk sizes; a beat is emitted once its next reference is known and every
signal covers it, and the samples no pending beat can need are trimmed (memory: the
references' latency behind the signals plus one beat). Every beat depends only on the
samples and references, so any chunking gives the beats of :func:`analyse_measured`, which
runs the analyzer on whole arrays.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from bcg_nodes.core.analysis import BeatRecord, _IndexedBuffer
from bcg_nodes.core.checks import positive
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.waves import (
    SCALE,
    SIGNALS,
    WRIST,
    PairResult,
    SignalResult,
    SignalSpec,
    WaveResult,
    detect_waves,
)

__all__ = [
    'MEASURED',
    'PEP_RANGE_S',
    'REFERENCES',
    'BeatReference',
    'MeasuredAnalyzer',
    'analyse_measured',
    'beat_record',
    'check_signals',
    'default_specs',
    'not_measured',
    'search_offsets',
    'signal_waves',
]

REFERENCES = ('bp_onset', 'ecg_r', 'bcg_j')
"""What times a measured beat: the BP foot, the ECG R peak or the BCG J peak."""
MEASURED = ('scale', 'wrist')
"""The measured signals, by :class:`~bcg_nodes.core.analysis.BeatRecord` field: scale
displacement (m) and wrist acceleration (m/s^2)."""
PEP_RANGE_S = (0.05, 0.13)
"""Pre-ejection periods (s, R peak to aortic foot) the ``'ecg_r'`` windows allow for."""

_MARGIN = 2  # samples around a beat for the parabola (as the model's analysis)


@dataclass(frozen=True)
class BeatReference:
    """The instant that times one beat.

    Attributes
    ----------
    index : int
        Stream sample index of the reference (BP foot, R peak or J peak).
    kind : str
        One of :data:`REFERENCES`.
    quality : float
        The detector's signal-quality index (0..1 or -1..1); NaN if it gives none.
    valid : bool
        False: the beat it starts is invalid.
    invalid_reason : str
        Why not valid (the beat's reason).
    """

    index: int
    kind: str
    quality: float = math.nan
    valid: bool = True
    invalid_reason: str = ''


def default_specs(reference: str) -> dict[str, SignalSpec]:
    """The wave windows of ``'scale'`` and ``'wrist'`` for a reference kind (module docstring).

    Each first wave's window is timed from the search start, ``reference +
    search_offsets(reference)[signal]``; each later wave's from the wave before it.
    """
    _check_reference(reference)
    if reference == 'ecg_r':
        return {
            'scale': SCALE.with_windows(I=(0.05, 0.20)),
            'wrist': WRIST.with_windows(J=(0.06, 0.21)),
        }
    if reference == 'bcg_j':
        return {
            'scale': SCALE.with_windows(I=(0.0, 0.11)),
            'wrist': WRIST.with_windows(J=(0.0, 0.13)),
        }
    return {'scale': SCALE, 'wrist': WRIST}


def search_offsets(reference: str) -> dict[str, float]:
    """Where the search for each signal's first wave starts, s after the reference (<= 0):
    -0.12 (scale) and -0.09 (wrist) for ``'bcg_j'``, 0 otherwise (module docstring)."""
    _check_reference(reference)
    if reference == 'bcg_j':
        return {'scale': -0.12, 'wrist': -0.09}
    return {'scale': 0.0, 'wrist': 0.0}


def _check_reference(reference: str) -> None:
    if reference not in REFERENCES:
        raise ParameterError(f'reference = {reference!r}: give one of {", ".join(REFERENCES)}')


def signal_waves(
    x: np.ndarray,
    sample_rate: float,
    reference: float,
    end: float,
    spec: SignalSpec,
    offset_s: float = 0.0,
) -> SignalResult:
    """The waves of one signal in one beat, timed from its reference.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The signal around the beat (``spec.unit``).
    sample_rate : float
        Hz.
    reference, end : float
        The beat's reference and the next one, as fractional indices into ``x``.
    spec : SignalSpec
    offset_s : float
        The search start, s after the reference (:func:`search_offsets`); the beat's span
        for the search is ``reference + offset .. end + offset``.

    Returns
    -------
    SignalResult
        :func:`~bcg_nodes.core.waves.detect_waves` from the search start, its times moved
        to seconds after the reference (negative before it).
    """
    shift = offset_s * sample_rate
    found = detect_waves(x, sample_rate, reference + shift, spec, end=end + shift)
    start = 'the reference' if offset_s == 0 else f'the search start (reference {offset_s:+.3f} s)'
    waves = tuple(
        replace(w, time_after_onset=w.time_after_onset + offset_s)
        if w.found
        else replace(w, missing_reason=w.missing_reason.replace('the onset', start))
        for w in found.waves
    )
    return replace(found, waves=waves)


def not_measured(name: str) -> SignalResult:
    """The result of a signal the recording does not have (``'scale'``, ``'wrist'`` or
    ``'force'``): every wave missing, ``'not measured'``; signal and unit as in
    :data:`~bcg_nodes.core.waves.SIGNALS`."""
    spec = SIGNALS[name]
    waves = tuple(
        WaveResult(w.label, w.polarity, False, 'not measured', math.nan, math.nan)
        for w in spec.waves
    )
    pairs = tuple(
        PairResult(a.label, b.label, False, math.nan, math.nan)
        for a, b in zip(spec.waves, spec.waves[1:])
    )
    return SignalResult(spec.signal, spec.unit, waves, pairs)


def beat_record(
    beat_index: int,
    reference_index: int,
    sample_rate: float,
    duration: float,
    reasons: Sequence[str],
    results: Mapping[str, SignalResult],
) -> BeatRecord:
    """A measured beat's record: onset = the reference (index, index / rate in s),
    ``duration`` (s), invalid when there are ``reasons``; the signals not in ``results``
    and the force :func:`not_measured`."""
    return BeatRecord(
        beat_index,
        int(reference_index),
        reference_index / sample_rate,
        duration,
        not reasons,
        '; '.join(reasons),
        results['scale'] if 'scale' in results else not_measured('scale'),
        results['wrist'] if 'wrist' in results else not_measured('wrist'),
        not_measured('force'),
    )


class MeasuredAnalyzer:
    """Streaming per-beat wave analysis of measured signals on given beat references.

    Parameters
    ----------
    sample_rate : float
        Hz, shared by the signals and the references' indices.
    reference : str
        The references' kind (:data:`REFERENCES`): sets the default windows.
    signals : sequence of str
        The measured signals (:data:`MEASURED`); the others are reported ``'not measured'``.
    specs : mapping, optional
        ``{'scale': SignalSpec, 'wrist': SignalSpec}``, each replacing the default of
        :func:`default_specs` (its first window timed from the search start).
    max_beat_s : float
        Longer beats (reference to next) are invalid (s, default 2 = 30 bpm); their waves
        are searched in the first ``max_beat_s`` only.
    offsets : mapping, optional
        Search starts, s after the reference, replacing :func:`search_offsets`'s.

    Feed :meth:`add_references` and :meth:`add_signal` in any order and chunking; each
    returns the beats that became complete. :meth:`flush` at the end.
    """

    def __init__(
        self,
        sample_rate: float,
        reference: str,
        signals: Sequence[str] = MEASURED,
        specs: Mapping[str, SignalSpec] | None = None,
        max_beat_s: float = 2.0,
        *,
        offsets: Mapping[str, float] | None = None,
    ) -> None:
        self.sample_rate = positive('MeasuredAnalyzer', 'sample_rate', sample_rate, 'Hz')
        _check_reference(reference)
        self.reference = reference
        self.signals = check_signals(signals)
        self.specs = {**default_specs(reference), **_known(specs or {}, 'specs')}
        offs = {**search_offsets(reference), **_known(offsets or {}, 'offsets')}
        for name, off in offs.items():
            if not (math.isfinite(off) and -max_beat_s < off <= 0):
                raise ParameterError(
                    f'offsets[{name!r}] = {off!r} s: give -max_beat_s < offset <= 0'
                )
        self.offsets = offs
        self.max_beat_s = positive('MeasuredAnalyzer', 'max_beat_s', max_beat_s, 's')
        self._max_n = math.ceil(self.max_beat_s * self.sample_rate)
        self.reset()

    def reset(self) -> None:
        """Forget the signals, references and spans."""
        self._buffers = {name: _IndexedBuffer() for name in self.signals}
        self._refs: list[BeatReference] = []  # not yet emitted, by index; the last has no end
        self._last: int | None = None  # the last reference's index taken
        self._beats = 0  # beats numbered so far
        self._flags: list[FlaggedSpan] = []
        self.dropped_references = 0
        """References ignored: at or before one already taken (late or repeated)."""

    @property
    def buffered_samples(self) -> dict[str, int]:
        """Samples held now per signal (trimmed behind the pending beats)."""
        return {name: int(buf.data.size) for name, buf in self._buffers.items()}

    # -- inputs ---------------------------------------------------------------------------

    def add_references(self, refs: Sequence[BeatReference]) -> list[BeatRecord]:
        """Beat references (any order within the call; of this analyzer's kind). One at or
        before a reference already taken is dropped (:attr:`dropped_references`)."""
        for ref in sorted(refs, key=lambda r: r.index):
            if ref.kind != self.reference:
                raise InputError(
                    f'a {ref.kind!r} reference given to an analyzer of {self.reference!r} beats'
                )
            if self._last is not None and ref.index <= self._last:
                self.dropped_references += 1
                continue
            self._refs.append(replace(ref, index=int(ref.index)))
            self._last = int(ref.index)
        return self._emit()

    def add_signal(self, name: str, first_sample_index: int, x: np.ndarray) -> list[BeatRecord]:
        """Samples of ``name`` ('scale': displacement, m; 'wrist': acceleration, m/s^2),
        shape (n,), the first at stream index ``first_sample_index``. A jump forward of the
        index is a gap; samples at or before ones already taken are dropped."""
        if name not in self._buffers:
            raise InputError(
                f"signal {name!r} is not one of this analyzer's ({', '.join(self.signals)})"
            )
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 1:
            raise InputError(f'{name} samples must be a 1-D array, got shape {x.shape}')
        self._buffers[name].add(int(first_sample_index), x)
        return self._emit()

    def add_spans(self, spans: Sequence[FlaggedSpan]) -> None:
        """Flagged spans (stream indices): the beats touching one are invalid, its reason
        named. Beats already emitted are not changed."""
        self._flags = sorted({*self._flags, *spans}, key=lambda f: (f.start, f.stop, f.reason))

    def flush(self) -> list[BeatRecord]:
        """End of the streams: every beat the signals cover; the rest, and the last
        reference (no next one, so no beat), are dropped."""
        out = self._emit()
        self._refs.clear()
        return out

    # -- beats ----------------------------------------------------------------------------

    def _bounds(self, ref: int, end: int) -> dict[str, tuple[int, int]]:
        """Per signal, the samples [lo, hi) a beat from ``ref`` to ``end`` needs: its search
        span (both moved by the signal's offset) and a margin for the parabola."""
        out = {}
        for name in self.signals:
            shift = self.offsets[name] * self.sample_rate
            out[name] = (
                math.floor(ref + shift) - _MARGIN,
                math.ceil(end + shift) + _MARGIN + 1,
            )
        return out

    def _emit(self) -> list[BeatRecord]:
        out: list[BeatRecord] = []
        while len(self._refs) >= 2:
            ref, nxt = self._refs[0], self._refs[1]
            end = min(nxt.index, ref.index + self._max_n)
            bounds = self._bounds(ref.index, end)
            if not all(self._buffers[s].covers(hi) for s, (_, hi) in bounds.items()):
                break
            out.append(self._analyse(ref, nxt, end, bounds))
            self._refs.pop(0)
        if self._refs:  # no later beat needs samples before the first pending one's
            first = self._refs[0].index
            bounds = self._bounds(first, first)
            for name, (lo, _) in bounds.items():
                self._buffers[name].trim(lo)
            keep = min(lo for lo, _ in bounds.values())
            if self._flags and self._flags[0].stop <= keep:
                self._flags = [f for f in self._flags if f.stop > keep]
        return out

    def _analyse(
        self,
        ref: BeatReference,
        nxt: BeatReference,
        end: int,
        bounds: Mapping[str, tuple[int, int]],
    ) -> BeatRecord:
        duration = (nxt.index - ref.index) / self.sample_rate
        reasons = [] if ref.valid else [ref.invalid_reason or f'invalid {ref.kind} reference']
        if duration > self.max_beat_s:
            reasons.append(f'beat of {duration:.3f} s is longer than {self.max_beat_s:g} s')
        lo = min(b[0] for b in bounds.values())
        hi = max(b[1] for b in bounds.values())
        reasons += [
            f'{f.reason} at samples {f.start}-{f.stop} (flagged in the record)'
            for f in self._flags
            if f.start < hi and f.stop > lo
        ]
        results = {}
        for name, (s_lo, s_hi) in bounds.items():
            x, s_lo, why = self._samples(name, s_lo, s_hi)
            reasons += why
            results[name] = signal_waves(
                x,
                self.sample_rate,
                ref.index - s_lo,
                end - s_lo,
                self.specs[name],
                self.offsets[name],
            )
        number = self._beats
        self._beats += 1
        return beat_record(number, ref.index, self.sample_rate, duration, reasons, results)

    def _samples(self, name: str, lo: int, hi: int) -> tuple[np.ndarray, int, list[str]]:
        """Samples [lo, hi) of a signal (non-finite ones as 0), the index of the first one
        (later than ``lo`` when only the margin lies before the stream) and what is wrong
        with them."""
        buf = self._buffers[name]
        why = []
        gap = buf.gap_in(lo, hi)
        if gap is not None:
            why.append(f'gap in the {name} stream at samples {gap[0]}-{gap[1]}')
        if lo + _MARGIN < buf.base:
            why.append(f'the {name} stream starts after this beat begins')
            x = np.concatenate((np.full(buf.base - lo, np.nan), buf.window(buf.base, hi)))
            gap = (lo, buf.base)
        else:
            lo = max(lo, buf.base)
            x = buf.window(lo, hi)
        if not math.isfinite(x @ x):  # the usual beat: all finite, one pass
            if gap is None and not np.isfinite(x).all():
                why.append(f'non-finite {name} samples')
            x = np.nan_to_num(x)
        return x, lo, why


def check_signals(signals: Sequence[str]) -> tuple[str, ...]:
    """``signals`` as a tuple when it names one or both of :data:`MEASURED`, each once."""
    names = tuple(signals)
    bad = [s for s in names if s not in MEASURED]
    if bad or not names or len(set(names)) != len(names):
        raise ParameterError(
            f'signals = {names!r}: give one or both of {", ".join(MEASURED)}, each once'
        )
    return names


def _known(given: Mapping[str, object], what: str) -> dict[str, object]:
    unknown = sorted(set(given) - set(MEASURED))
    if unknown:
        raise ParameterError(f'{what} has {unknown}: give {" or ".join(MEASURED)}')
    return dict(given)


def analyse_measured(
    sample_rate: float,
    references: Sequence[BeatReference | int],
    *,
    scale: np.ndarray | None = None,
    wrist: np.ndarray | None = None,
    spans: Sequence[FlaggedSpan] = (),
    reference: str = 'ecg_r',
    specs: Mapping[str, SignalSpec] | None = None,
    max_beat_s: float = 2.0,
    offsets: Mapping[str, float] | None = None,
) -> list[BeatRecord]:
    """The measured beats of whole arrays (sample 0 = stream index 0), through
    :class:`MeasuredAnalyzer` (the streaming code path).

    Parameters
    ----------
    sample_rate : float
        Hz.
    references : sequence of BeatReference or int
        The beat references; a plain index is a valid reference of kind ``reference``.
    scale, wrist : ndarray, shape (n,), optional
        Scale displacement (m), wrist acceleration (m/s^2); at least one.
    spans, reference, specs, max_beat_s, offsets
        As in :class:`MeasuredAnalyzer` and :meth:`MeasuredAnalyzer.add_spans`.
    """
    given = {'scale': scale, 'wrist': wrist}
    signals = tuple(name for name, x in given.items() if x is not None)
    if not signals:
        raise InputError('no signal to analyse: give scale and/or wrist samples')
    analyzer = MeasuredAnalyzer(sample_rate, reference, signals, specs, max_beat_s, offsets=offsets)
    analyzer.add_spans(list(spans))
    refs = [
        r if isinstance(r, BeatReference) else BeatReference(int(r), reference) for r in references
    ]
    beats = analyzer.add_references(refs)
    for name in signals:
        beats += analyzer.add_signal(name, 0, np.asarray(given[name]))
    return beats + analyzer.flush()
