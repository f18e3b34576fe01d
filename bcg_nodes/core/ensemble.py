"""N-beat gated ensemble averages of measured BCG, and the waves of the average.

Measured BCG is usually read on gated averages: the signal cut into windows around each
beat's reference (R peak, J peak or BP foot), N windows averaged sample by sample, and the
waves read off the average, where the noise that is not locked to the beat has fallen by
about 1/sqrt(N) (Inan et al., "Ballistocardiography and seismocardiography: a review of
recent advances", IEEE J Biomed Health Inform 19(5):1414-1427, 2015). The windows and the
mean +- SD are :func:`bcg_nodes.core.averaging.aligned_beats` and
:func:`~bcg_nodes.core.averaging.ensemble_mean_sd`; the waves of the mean are
:func:`bcg_nodes.core.measured_analysis.signal_waves` with the reference kind's windows,
timed from the reference, as in the per-beat analysis.

* :func:`ensemble_average`: the :class:`Ensemble` of given windows;
* :class:`EnsembleAverager`: streaming, beat records and signal chunks in; every ``n_beats``
  valid beats (non-overlapping groups; invalid beats and beats whose window is not finite
  are skipped, not averaged, and the group goes on after them) one :class:`Ensemble`;
* :func:`whole_ensemble`: all the beats of a recording in one (for comparison and fits).

Windows run ``pre_s`` before to ``post_s`` after the reference (defaults 0.2 and 0.6 s:
room for the search start 0.12 s before a J reference, and the waves up to about 0.25 s
after the reference with the after-waves). The waves of the mean are searched up to the
mean beat duration after the reference (the window's end at most).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bcg_nodes.core.analysis import BeatRecord, _IndexedBuffer
from bcg_nodes.core.averaging import aligned_beats, ensemble_mean_sd
from bcg_nodes.core.checks import positive
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_analysis import (
    MEASURED,
    beat_record,
    check_signals,
    default_specs,
    search_offsets,
    signal_waves,
)
from bcg_nodes.core.waves import SignalSpec

__all__ = ['Ensemble', 'EnsembleAverager', 'ensemble_average', 'whole_ensemble']


@dataclass(frozen=True, eq=False)
class Ensemble:
    """One gated ensemble average.

    Attributes
    ----------
    first_beat_index : int
        ``beat_index`` of its first beat.
    n_beats : int
        Beats averaged.
    reference_index : int
        Stream sample index of the first beat's reference.
    times : ndarray, shape (n_window,)
        s after the reference.
    mean, sd : dict of str to ndarray, shape (n_window,)
        Per signal (``'scale'`` m, ``'wrist'`` m/s^2): the mean and the sample SD over the
        beats (``ddof=1``; 0 for one beat). The mean's standard error is ``sd /
        sqrt(n_beats)``.
    record : BeatRecord
        The waves of the mean (times after the reference); ``beat_index`` = the ensemble's
        number, ``onset_sample_index`` = ``reference_index``, ``duration`` = the beats'
        mean duration (s); ``valid`` False only for a partial ensemble (fewer beats than
        asked, :meth:`EnsembleAverager.flush`).
    beat_indices : tuple of int
        ``beat_index`` of every beat averaged.
    """

    first_beat_index: int
    n_beats: int
    reference_index: int
    times: np.ndarray
    mean: dict[str, np.ndarray]
    sd: dict[str, np.ndarray]
    record: BeatRecord
    beat_indices: tuple[int, ...] = ()


def ensemble_average(
    sample_rate: float,
    windows: Mapping[str, np.ndarray],
    n_before: int,
    *,
    reference: str,
    duration: float,
    beat_indices: Sequence[int] = (),
    reference_index: int = 0,
    ensemble_index: int = 0,
    invalid_reason: str = '',
    specs: Mapping[str, SignalSpec] | None = None,
    offsets: Mapping[str, float] | None = None,
) -> Ensemble:
    """The ensemble of beat windows and the waves of its mean.

    Parameters
    ----------
    sample_rate : float
        Hz.
    windows : mapping of str to ndarray, shape (n_beats, n_window)
        Per signal (``'scale'``, ``'wrist'``) the beats' windows, sample ``n_before`` of
        each at its reference (e.g. a row of :func:`~bcg_nodes.core.averaging.aligned_beats`).
    n_before : int
        Window samples before the reference.
    reference : str
        The references' kind (:data:`~bcg_nodes.core.measured_analysis.REFERENCES`).
    duration : float
        Mean beat duration (s): the waves are searched up to it after the reference.
    beat_indices : sequence of int
        ``beat_index`` of each beat (default 0, 1, ...).
    reference_index, ensemble_index : int
        The first beat's reference (stream index) and the ensemble's number.
    invalid_reason : str
        Non-empty: the record is invalid with this reason.
    specs, offsets : mapping, optional
        As in :class:`~bcg_nodes.core.measured_analysis.MeasuredAnalyzer`.
    """
    fs = positive('ensemble_average', 'sample_rate', sample_rate, 'Hz')
    if not windows:
        raise InputError('no signal to average')
    unknown = sorted(set(windows) - set(MEASURED))
    if unknown:
        raise ParameterError(f'windows has {unknown}: give {" or ".join(MEASURED)}')
    specs = {**default_specs(reference), **(specs or {})}
    offsets = {**search_offsets(reference), **(offsets or {})}
    _check_pre(n_before, fs, {name: offsets[name] for name in windows})
    mean, sd, results = {}, {}, {}
    n_window = n_beats = 0
    for name, w in windows.items():
        w = np.asarray(w, dtype=np.float64)
        if w.ndim != 2:
            raise InputError(f'{name} windows must be (n_beats, n_window), got shape {w.shape}')
        n_beats, n_window = w.shape
        mean[name], sd[name] = ensemble_mean_sd(w)
        results[name] = signal_waves(
            mean[name], fs, n_before, n_before + duration * fs, specs[name], offsets[name]
        )
    indices = tuple(int(i) for i in beat_indices) or tuple(range(n_beats))
    if len(indices) != n_beats or len(set(map(np.shape, windows.values()))) != 1:
        raise InputError('every signal needs one window per beat, all of one length')
    record = beat_record(
        ensemble_index,
        reference_index,
        fs,
        duration,
        [invalid_reason] if invalid_reason else [],
        results,
    )
    times = (np.arange(n_window) - n_before) / fs
    return Ensemble(indices[0], n_beats, int(reference_index), times, mean, sd, record, indices)


def _window_samples(sample_rate: float, pre_s: float, post_s: float) -> tuple[int, int]:
    """(n_before, n_after) samples of a window ``pre_s`` before to ``post_s`` after."""
    if not (math.isfinite(pre_s) and math.isfinite(post_s) and pre_s >= 0 and post_s > 0):
        raise ParameterError(
            f'pre_s = {pre_s!r}, post_s = {post_s!r}: give pre_s >= 0, post_s > 0 (s)'
        )
    return round(pre_s * sample_rate), max(2, round(post_s * sample_rate))


def _check_pre(n_before: int, sample_rate: float, offsets: Mapping[str, float]) -> None:
    """The window must start before every signal's search start (and its parabola)."""
    for name, off in offsets.items():
        if n_before + off * sample_rate < 1:
            raise ParameterError(
                f'pre_s = {n_before / sample_rate:g} s: the {name} waves are sought from '
                f'{-off:g} s before the reference; give pre_s > {-off + 1 / sample_rate:g} s'
            )


class EnsembleAverager:
    """Streaming gated averages: every ``n_beats`` valid beats one :class:`Ensemble`.

    Parameters
    ----------
    sample_rate : float
        Hz.
    n_beats : int
        Beats per ensemble (>= 1; default 10). Groups do not overlap.
    reference : str
        The beats' reference kind (:data:`~bcg_nodes.core.measured_analysis.REFERENCES`):
        the windows of the waves on the mean.
    signals : sequence of str
        The signals averaged (``'scale'``, ``'wrist'``); each must be fed.
    pre_s, post_s : float
        The window around each reference (s).
    specs, offsets : mapping, optional
        As in :class:`~bcg_nodes.core.measured_analysis.MeasuredAnalyzer`.

    Feed the beats (:meth:`add_beats`, e.g. a
    :class:`~bcg_nodes.core.measured_analysis.MeasuredAnalyzer`'s records, in order) and the
    signals (:meth:`add_signal`, as to the analyzer) in any order and chunking; each returns
    the ensembles completed. A beat is averaged once the signals cover its window; invalid
    beats, and beats whose window has a gap, non-finite samples or lies before a signal's
    start, are skipped (:attr:`skipped`). Signal samples are kept from the first window
    still needed on (memory: the beats' latency behind the signals plus one window).
    """

    def __init__(
        self,
        sample_rate: float,
        n_beats: int = 10,
        *,
        reference: str,
        signals: Sequence[str] = MEASURED,
        pre_s: float = 0.2,
        post_s: float = 0.6,
        specs: Mapping[str, SignalSpec] | None = None,
        offsets: Mapping[str, float] | None = None,
    ) -> None:
        self.sample_rate = positive('EnsembleAverager', 'sample_rate', sample_rate, 'Hz')
        if isinstance(n_beats, bool) or not isinstance(n_beats, (int, np.integer)) or n_beats < 1:
            raise ParameterError(f'n_beats = {n_beats!r}: give an integer >= 1')
        self.n_beats = int(n_beats)
        default_specs(reference)  # checks the kind
        self.reference = reference
        self.signals = check_signals(signals)
        self._pre, self._post = _window_samples(self.sample_rate, pre_s, post_s)
        _check_pre(self._pre, self.sample_rate, {**search_offsets(reference), **(offsets or {})})
        self._specs, self._offsets = specs, offsets
        self.reset()

    def reset(self) -> None:
        """Forget beats, signals and the group in progress."""
        self._buffers = {name: _IndexedBuffer() for name in self.signals}
        self._pending: list[BeatRecord] = []  # valid beats waiting for their samples
        self._group: list[tuple[BeatRecord, dict[str, np.ndarray]]] = []
        self._last: int | None = None  # the last beat's reference index taken
        self._count = 0  # ensembles made
        self.skipped = 0
        """Beats not averaged: invalid, or their window not whole and finite."""

    @property
    def buffered_samples(self) -> dict[str, int]:
        """Samples held now per signal."""
        return {name: int(buf.data.size) for name, buf in self._buffers.items()}

    def add_beats(self, records: Sequence[BeatRecord]) -> list[Ensemble]:
        """Beat records, in stream order (one at or before a beat already taken is
        ignored)."""
        for r in records:
            if self._last is not None and r.onset_sample_index <= self._last:
                continue
            self._last = r.onset_sample_index
            if r.valid:
                self._pending.append(r)
            else:
                self.skipped += 1
        return self._advance()

    def add_signal(self, name: str, first_sample_index: int, x: np.ndarray) -> list[Ensemble]:
        """Samples of ``name`` (shape (n,)), the first at stream index
        ``first_sample_index``; a jump forward of the index is a gap."""
        if name not in self._buffers:
            raise InputError(
                f"signal {name!r} is not one of this averager's ({', '.join(self.signals)})"
            )
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 1:
            raise InputError(f'{name} samples must be a 1-D array, got shape {x.shape}')
        self._buffers[name].add(int(first_sample_index), x)
        return self._advance()

    def flush(self, partial: bool = True) -> list[Ensemble]:
        """End of the streams: the beats the signals cover; then, with ``partial``, the
        group in progress as an ensemble of fewer beats, its record invalid ('partial
        ensemble: k of N beats'). Starts over."""
        out = self._advance()
        if partial and self._group:
            out.append(self._make(f'partial ensemble: {len(self._group)} of {self.n_beats} beats'))
        self.reset()
        return out

    def _advance(self) -> list[Ensemble]:
        out: list[Ensemble] = []
        while self._pending:
            r = self._pending[0]
            lo, hi = r.onset_sample_index - self._pre, r.onset_sample_index + self._post
            if not all(buf.covers(hi) for buf in self._buffers.values()):
                break
            self._pending.pop(0)
            windows = {}
            for name, buf in self._buffers.items():
                if lo < buf.base:
                    break
                w, used = aligned_beats(buf.window(lo, hi), [self._pre], self._pre, self._post)
                if not used[0]:
                    break
                windows[name] = w[0, 0]
            else:
                self._group.append((r, windows))
                if len(self._group) == self.n_beats:
                    out.append(self._make(''))
                continue
            self.skipped += 1
        keep = self._pending[0].onset_sample_index if self._pending else self._last
        if keep is not None:  # later beats start after it
            for buf in self._buffers.values():
                buf.trim(keep - self._pre + (0 if self._pending else 1))
        return out

    def _make(self, invalid_reason: str) -> Ensemble:
        beats = [r for r, _ in self._group]
        ens = ensemble_average(
            self.sample_rate,
            {name: np.stack([w[name] for _, w in self._group]) for name in self.signals},
            self._pre,
            reference=self.reference,
            duration=float(np.mean([r.duration for r in beats])),
            beat_indices=[r.beat_index for r in beats],
            reference_index=beats[0].onset_sample_index,
            ensemble_index=self._count,
            invalid_reason=invalid_reason,
            specs=self._specs,
            offsets=self._offsets,
        )
        self._count += 1
        self._group = []
        return ens


def whole_ensemble(
    fs: float,
    reference_indices: Sequence[int] | np.ndarray,
    signals: Mapping[str, np.ndarray],
    pre_s: float = 0.2,
    post_s: float = 0.6,
    reference: str = 'ecg_r',
    *,
    specs: Mapping[str, SignalSpec] | None = None,
    offsets: Mapping[str, float] | None = None,
) -> Ensemble:
    """One ensemble of all the beats of a recording.

    Parameters
    ----------
    fs : float
        Hz.
    reference_indices : sequence of int, shape (n_beats,)
        The valid beats' references (sample indices into the signals, increasing).
    signals : mapping of str to ndarray, shape (n,)
        ``'scale'`` (m) and/or ``'wrist'`` (m/s^2), sample 0 = index 0, one length.
    pre_s, post_s, reference, specs, offsets
        As in :class:`EnsembleAverager`.

    Returns
    -------
    Ensemble
        Of the beats whose window lies inside the signals and is finite in every signal
        (``beat_indices``: their positions in ``reference_indices``); duration = the median
        interval between the references.
    """
    rate = positive('whole_ensemble', 'fs', fs, 'Hz')
    refs = np.asarray(reference_indices, dtype=np.int64).reshape(-1)
    names = [n for n in MEASURED if n in signals]
    if not names or set(signals) - set(MEASURED):
        raise ParameterError(f'signals has {sorted(signals)}: give {" and/or ".join(MEASURED)}')
    lengths = {np.asarray(signals[n]).shape for n in names}
    if len(lengths) != 1:
        raise InputError(f'the signals differ in length: {sorted(lengths)}')
    pre, post = _window_samples(rate, pre_s, post_s)
    w, used = aligned_beats(
        np.stack([np.asarray(signals[n], np.float64) for n in names]), refs, pre, post
    )
    if not used.any():
        raise InputError(
            f'no beat of {refs.size} has its window ({pre_s:g} s before to {post_s:g} s '
            f'after the reference) inside the signals and finite'
        )
    duration = float(np.median(np.diff(refs))) / rate if refs.size > 1 else post / rate
    first = int(np.flatnonzero(used)[0])
    return ensemble_average(
        rate,
        {n: w[k] for k, n in enumerate(names)},
        pre,
        reference=reference,
        duration=duration,
        beat_indices=np.flatnonzero(used).tolist(),
        reference_index=int(refs[first]),
        specs=specs,
        offsets=offsets,
    )
