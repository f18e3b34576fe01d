"""Measured streams -> beat references -> per-beat waves and N-beat ensemble averages.

What the ``measured_analysis`` node runs per chunk and :func:`analyse_streams` on whole
arrays, so the two give the same beats by construction. The streams of one measured
recording share one sample grid (the import puts them there):

=========  ==========================================  =====
stream     what                                        unit
=========  ==========================================  =====
``ecg``    ECG lead                                    V
``bp``     aortic-root pressure P0 (``/bp/aortic``)    Pa
``scale``  scale displacement                          m
``wrist``  wrist acceleration, head-to-foot axis       m/s^2
=========  ==========================================  =====

Beat reference (``reference``), the first that applies with ``'auto'``:

1. ``'ecg_r'``: ECG R peaks (:class:`~bcg_nodes.core.r_peaks.RPeakDetector`, wfdb's XQRS);
2. ``'bp_onset'``: the feet of P0 (:class:`~bcg_nodes.core.onsets.OnsetDetector`, the
   model's own beats);
3. ``'bcg_j'``: J peaks of the BCG alone (:class:`~bcg_nodes.core.j_peaks.JPeakDetector`,
   heart-rate consistent, with a per-beat SQI), on ``reference_signal`` (the scale
   displacement when there is one, else the wrist acceleration).

When the beats come from the ECG or the BP, the BCG is checked for artefacts too: the
J-peak detector runs on the first BCG for its flagged spans only (movement, non-finite
samples, flat line), and the band-passed BCG is held until that check has covered it, so a
beat never goes out before the span that makes it invalid (latency: one detector block and
its context, about 12.5 s).

The BCG is band-passed first (:mod:`bcg_nodes.core.bcg_filter`: linear phase, its delay
taken off, so no wave moves; respiration, drift and offsets removed), then the references and
the band-passed BCG go to one :class:`~bcg_nodes.core.measured_analysis.MeasuredAnalyzer`
(I/J/K of the scale, J/K/L of the wrist, waves timed from the reference), its beats to an
:class:`~bcg_nodes.core.ensemble.EnsembleAverager` (every ``ensemble_beats`` valid beats one
gated average). The detector's flagged spans (non-finite samples, lead-off, movement) and the
record's own (:meth:`MeasuredPipeline.add_spans`) make the beats they touch invalid.

Continuity: a chunk that starts past the end of its stream (a gap) flags the missing
samples and restarts the reference detector after it; samples already seen are dropped.
Everything is chunk-invariant: the detectors run on fixed blocks of the stream's own indices
(:mod:`bcg_nodes.core.blockwise`), the analyzer aligns streams by sample index.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from bcg_nodes.core.analysis import BeatRecord
from bcg_nodes.core.bcg_filter import BandPass, LinearPhaseFilter
from bcg_nodes.core.ensemble import Ensemble, EnsembleAverager
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.j_peaks import JPeakConfig, JPeakDetector
from bcg_nodes.core.measured_analysis import BeatReference, MeasuredAnalyzer
from bcg_nodes.core.onsets import OnsetDetector
from bcg_nodes.core.r_peaks import RPeakConfig, RPeakDetector
from bcg_nodes.core.spans import FlaggedSpan

__all__ = [
    'REFERENCE_CHOICES',
    'STREAMS',
    'MeasuredOutput',
    'MeasuredPipeline',
    'analyse_streams',
    'choose_reference',
]

STREAMS = ('ecg', 'bp', 'scale', 'wrist')
"""The measured streams the pipeline reads (module docstring: what and in which unit)."""
BCG_STREAMS = ('scale', 'wrist')
REFERENCE_CHOICES = ('auto', 'ecg_r', 'bp_onset', 'bcg_j')
_NEEDS = {'ecg_r': 'ecg', 'bp_onset': 'bp'}
DEFAULT_BAND = BandPass()


def choose_reference(
    streams: Collection[str], reference: str = 'auto', reference_signal: str | None = None
) -> tuple[str, str]:
    """``(reference kind, stream it is detected on)`` for the streams a recording has.

    Raises
    ------
    ParameterError
        An unknown reference or stream, or a reference whose stream is missing (the message
        says which streams there are).
    """
    have = [s for s in STREAMS if s in streams]
    unknown = sorted(set(streams) - set(STREAMS))
    if unknown:
        raise ParameterError(f'unknown measured stream(s) {unknown}; streams: {", ".join(STREAMS)}')
    if reference not in REFERENCE_CHOICES:
        raise ParameterError(f'reference {reference!r}: use one of {", ".join(REFERENCE_CHOICES)}')
    bcg = [s for s in BCG_STREAMS if s in streams]
    if not bcg:
        raise ParameterError(
            f'no BCG to analyse: the recording has {", ".join(have) or "no stream"}; it needs '
            'a scale displacement or a wrist acceleration'
        )
    if reference == 'auto':
        reference = next((k for k, s in _NEEDS.items() if s in streams), 'bcg_j')
    if reference in _NEEDS:
        if _NEEDS[reference] not in streams:
            raise ParameterError(
                f'reference {reference} needs the {_NEEDS[reference]} stream; the recording '
                f'has {", ".join(have)}'
            )
        return reference, _NEEDS[reference]
    signal = reference_signal or bcg[0]
    if signal not in bcg:
        raise ParameterError(
            f'reference_signal {signal!r}: J peaks are found on a BCG the recording has '
            f'({", ".join(bcg)})'
        )
    return reference, signal


@dataclass
class MeasuredOutput:
    """What became final: beats (in order) and ensemble averages."""

    beats: list[BeatRecord] = field(default_factory=list)
    ensembles: list[Ensemble] = field(default_factory=list)

    def extend(self, other: MeasuredOutput) -> None:
        self.beats += other.beats
        self.ensembles += other.ensembles


class MeasuredPipeline:
    """Streaming measured-BCG analysis (module docstring).

    Parameters
    ----------
    sample_rate : float
        Hz, shared by every stream.
    streams : collection of str
        The streams the recording has (:data:`STREAMS`); at least one BCG.
    reference : str
        One of :data:`REFERENCE_CHOICES` (default ``'auto'``).
    reference_signal : str, optional
        For ``'bcg_j'``: ``'scale'`` or ``'wrist'`` (default: scale when there is one).
    ensemble_beats : int
        Valid beats per gated ensemble average (>= 1; default 10).
    band : BandPass
        The band-pass of the BCG before its waves are read (default 0.5-30 Hz).
    r_config, j_config : optional
        Detector settings.
    specs : mapping, optional
        Wave search windows for the analyzer (default: those of the reference kind).
    counts : Counter, optional
        Where to count beats, invalid beats, spans, gaps and ensembles.
    """

    def __init__(
        self,
        sample_rate: float,
        streams: Collection[str],
        *,
        reference: str = 'auto',
        reference_signal: str | None = None,
        ensemble_beats: int = 10,
        r_config: RPeakConfig | None = None,
        j_config: JPeakConfig | None = None,
        specs: Mapping[str, object] | None = None,
        band: BandPass = DEFAULT_BAND,
        counts: Counter[str] | None = None,
    ) -> None:
        if not (isinstance(sample_rate, (int, float)) and math.isfinite(sample_rate)):
            raise ParameterError(f'sample_rate = {sample_rate!r}: give a finite rate in Hz')
        if sample_rate <= 0:
            raise ParameterError(f'sample_rate = {sample_rate!r} Hz: must be > 0')
        self.sample_rate = float(sample_rate)
        self.reference, self.reference_stream = choose_reference(
            streams, reference, reference_signal
        )
        self.signals = tuple(s for s in BCG_STREAMS if s in streams)
        self.streams = tuple(s for s in STREAMS if s in streams)
        self.counts: Counter[str] = Counter() if counts is None else counts
        self._r_config = r_config or RPeakConfig()
        self._j_config = j_config or JPeakConfig()
        self._analyzer = MeasuredAnalyzer(
            self.sample_rate, self.reference, signals=self.signals, specs=specs
        )
        self._ensembles = EnsembleAverager(
            self.sample_rate,
            ensemble_beats,
            reference=self.reference,
            signals=self.signals,
            specs=specs,  # type: ignore[arg-type]
        )
        self._filters = {name: LinearPhaseFilter(self.sample_rate, band) for name in self.signals}
        # the BCG's own artefact check when the beats come from elsewhere (ECG, BP): the
        # J-peak detector on the first BCG, its spans only (movement, non-finite, flat line);
        # the band-passed BCG waits for its verdict, so a beat never goes out before the span
        # that would make it invalid
        self._guard_stream = None if self.reference == 'bcg_j' else self.signals[0]
        self._guard = (
            None if self._guard_stream is None else JPeakDetector(self.sample_rate, self._j_config)
        )
        self._guard_origin = 0
        self._held: dict[str, list[tuple[int, np.ndarray]]] = {s: [] for s in self.signals}
        self._filter_origin = dict.fromkeys(self.signals, 0)
        self._filter_spans: set[tuple[int, int, str]] = set()
        self._position = dict.fromkeys(self.streams, 0)
        self._started: set[str] = set()
        self._detector = self._new_detector()
        self._origin = 0  # stream index of the detector's sample 0

    def _new_detector(self) -> RPeakDetector | JPeakDetector | OnsetDetector:
        if self.reference == 'ecg_r':
            return RPeakDetector(self.sample_rate, self._r_config)
        if self.reference == 'bp_onset':
            return OnsetDetector(self.sample_rate)
        return JPeakDetector(self.sample_rate, self._j_config)

    @property
    def buffered_samples(self) -> int:
        """Samples held now, every stage together (detectors, band-pass, the BCG waiting for
        its artefact check, analyzer, averager): bounded, however long the stream."""
        det = self._detector
        n = det.buffered_samples if isinstance(det, OnsetDetector) else det.runner.samples_held
        if self._guard is not None:
            n += self._guard.runner.samples_held
        n += sum(f.buffered_samples for f in self._filters.values())
        n += sum(y.size for held in self._held.values() for _, y in held)
        n += sum(self._analyzer.buffered_samples.values())
        n += sum(self._ensembles.buffered_samples.values())
        return int(n)

    def add_spans(self, spans: Sequence[FlaggedSpan]) -> None:
        """Spans of the record (stream indices): beats touching one are invalid."""
        self.counts['flagged_spans'] += len(spans)
        self._analyzer.add_spans(list(spans))

    def add(self, stream: str, first_sample_index: int, x: np.ndarray) -> MeasuredOutput:
        """Take one chunk of ``stream`` (shape (n,), the stream's unit) starting at stream
        index ``first_sample_index``; return what became final."""
        if stream not in self.streams:
            raise InputError(
                f"stream {stream!r} is not one of this recording's ({', '.join(self.streams)})"
            )
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 1:
            raise InputError(f'{stream} samples must be a 1-D array, got shape {x.shape}')
        first = int(first_sample_index)
        out = MeasuredOutput()
        pos = self._position[stream]
        if stream in self._started and first < pos:  # repeated samples: dropped
            x = x[pos - first :]
            first = pos
        if not x.size:
            return out
        if stream in self._started and first > pos:
            self.counts[f'{stream}_gaps'] += 1
            self.add_spans(
                [FlaggedSpan(pos, first, 'gap', stream, f'{first - pos} samples missing')]
            )
            if stream == self.reference_stream:
                out.extend(self._references(*self._detector_flush()))
                self._detector = self._new_detector()
                self._origin = first
            if stream == self._guard_stream:
                self._guard_spans(self._guard.flush()[1])  # type: ignore[union-attr]
                self._guard = JPeakDetector(self.sample_rate, self._j_config)
                self._guard_origin = first
            if stream in self.signals:
                out.extend(self._filtered(stream, *self._filters[stream].flush()))
                self._filter_origin[stream] = first
        elif stream not in self._started:
            if stream == self.reference_stream:
                self._origin = first
            if stream == self._guard_stream:
                self._guard_origin = first
            if stream in self.signals:
                self._filter_origin[stream] = first
        self._started.add(stream)
        self._position[stream] = first + x.size
        if stream == self.reference_stream:
            out.extend(self._references(*self._detector.process(x)))
        if stream == self._guard_stream:
            self._guard_spans(self._guard.process(x)[1])  # type: ignore[union-attr]
        if stream in self.signals:
            out.extend(self._filtered(stream, *self._filters[stream].process(x)))
        if self._guard is not None:
            out.extend(self._release(self._guard_origin + self._guard.runner.final_until))
        return out

    def _guard_spans(self, spans: list[FlaggedSpan]) -> None:
        o = self._guard_origin
        if spans:
            self.add_spans(
                [FlaggedSpan(s.start + o, s.stop + o, s.reason, s.channel, s.detail) for s in spans]
            )

    def _release(self, until: int | None) -> MeasuredOutput:
        """The held band-passed BCG up to stream index ``until`` (None: all) into the
        analyzer and the averager."""
        out = MeasuredOutput()
        for stream, held in self._held.items():
            while held:
                first, y = held[0]
                n = y.size if until is None else min(y.size, until - first)
                if n <= 0:
                    break
                if n < y.size:
                    held[0] = (first + n, y[n:])
                else:
                    held.pop(0)
                out.extend(self._beats(self._analyzer.add_signal(stream, first, y[:n])))
                done = self._ensembles.add_signal(stream, first, y[:n])
                self.counts['ensembles'] += len(done)
                out.ensembles += done
        return out

    def _filtered(
        self, stream: str, first: int, y: np.ndarray, spans: list[FlaggedSpan]
    ) -> MeasuredOutput:
        """Band-passed samples of a BCG stream (filter indices) into the analysis."""
        o = self._filter_origin[stream]
        new = [
            FlaggedSpan(s.start + o, s.stop + o, s.reason, stream, s.detail)
            for s in spans
            if (s.start + o, s.stop + o, s.reason) not in self._filter_spans
        ]  # the same edge of the other BCG stream is flagged once
        if new:
            self._filter_spans.update((s.start, s.stop, s.reason) for s in new)
            self.add_spans(new)
        if y.size:
            self._held[stream].append((first + o, y))
        return self._release(None) if self._guard is None else MeasuredOutput()

    def finish(self) -> MeasuredOutput:
        """End of the streams: the beats and ensembles still pending."""
        out = MeasuredOutput()
        if self._guard is not None and self._guard_stream in self._started:
            self._guard_spans(self._guard.flush()[1])
        for name in self.signals:
            if name in self._started:
                out.extend(self._filtered(name, *self._filters[name].flush()))
        out.extend(self._release(None))
        out.extend(self._references(*self._detector_flush()))
        out.extend(self._beats(self._analyzer.flush()))
        self._ensembles_flush(out)
        return out

    def _detector_flush(self) -> tuple[list[object], list[FlaggedSpan]]:
        return self._detector.flush()

    def _references(self, found: Sequence[object], spans: Sequence[FlaggedSpan]) -> MeasuredOutput:
        o = self._origin
        if spans:
            self.add_spans(
                [FlaggedSpan(s.start + o, s.stop + o, s.reason, s.channel, s.detail) for s in spans]
            )
        refs = [self._reference(d, o) for d in found]
        return self._beats(self._analyzer.add_references(refs)) if refs else MeasuredOutput()

    def _reference(self, d: object, origin: int) -> BeatReference:
        if self.reference == 'bp_onset':
            return BeatReference(int(d.sample_index) + origin, 'bp_onset')  # type: ignore[attr-defined]
        return BeatReference(
            int(d.index) + origin,  # type: ignore[attr-defined]
            self.reference,
            float(getattr(d, 'sqi', math.nan)),
            bool(getattr(d, 'valid', True)),
            str(getattr(d, 'invalid_reason', '')),
        )

    def _beats(self, beats: list[BeatRecord]) -> MeasuredOutput:
        out = MeasuredOutput(beats=beats)
        for b in beats:
            self.counts['beats'] += 1
            self.counts['invalid_beats'] += not b.valid
        out.ensembles = self._ensembles.add_beats(beats)
        self.counts['ensembles'] += len(out.ensembles)
        return out

    def _ensembles_flush(self, out: MeasuredOutput) -> None:
        done = self._ensembles.flush()
        self.counts['ensembles'] += len(done)
        out.ensembles += done


def analyse_streams(
    sample_rate: float,
    streams: Mapping[str, np.ndarray],
    *,
    spans: Sequence[FlaggedSpan] = (),
    **options: object,
) -> MeasuredOutput:
    """:class:`MeasuredPipeline` on whole arrays (``{stream: samples}``, one grid): the
    offline analysis of a measured recording, the node's code path."""
    pipe = MeasuredPipeline(sample_rate, tuple(streams), **options)  # type: ignore[arg-type]
    if spans:
        pipe.add_spans(spans)
    out = MeasuredOutput()
    if pipe.reference_stream in streams:
        out.extend(pipe.add(pipe.reference_stream, 0, streams[pipe.reference_stream]))
    for name, x in streams.items():
        if name != pipe.reference_stream and name in pipe.streams:
            out.extend(pipe.add(name, 0, x))
    out.extend(pipe.finish())
    return out
