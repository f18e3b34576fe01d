"""Beats of an arterial pressure stream: onset to next onset, with a quality check per beat.

A beat runs from one pressure foot (:mod:`bcg_nodes.core.onsets`) to the next. Each beat is
checked against plausibility rules in the spirit of the arterial-pressure signal-quality
index of Sun et al. 2006 ("An improved signal quality index for arterial blood pressure",
Computers in Cardiology 33): pulse pressure within a physiological range, a duration within
the heart-rate range, no abrupt change of duration against the recent beats (ectopic beats,
double detections in motion artefacts), and a single systolic peak (no oscillation riding on
the pulse). A beat that fails is returned with ``valid = False`` and the rule that failed, so
that it is reported but never counted; spans of bad samples (no beat at all) come back as
:class:`FlaggedSpan`.

Streaming: a beat is final when the next onset is; latency = one beat + the onset look-ahead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from bcg_nodes.core.checks import positive_fields
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.onsets import Onset, OnsetConfig, OnsetDetector, _median, savgol
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.units import PA_PER_MMHG as MMHG

__all__ = ['Beat', 'BeatConfig', 'BeatSegmenter', 'segment_beats']


@dataclass(frozen=True)
class BeatConfig:
    """Beat plausibility rules (SI units).

    Attributes
    ----------
    min_period_s, max_period_s : float
        Beat duration range (s); the defaults allow 30-200 bpm.
    max_period_change : float
        Largest relative change of duration against the median of the recent good beats.
    min_pulse_pa, max_pulse_pa : float
        Pulse pressure range (Pa); default 15-150 mmHg.
    max_peaks : int
        Most prominent maxima allowed in one beat (systolic peak, and a dicrotic wave).
    peak_prominence : float
        A maximum counts when its prominence exceeds this fraction of the pulse pressure.
    history : int
        Number of recent good beats the duration is compared with.
    """

    min_period_s: float = 0.30
    max_period_s: float = 2.0
    max_period_change: float = 0.30
    min_pulse_pa: float = 15.0 * MMHG
    max_pulse_pa: float = 150.0 * MMHG
    max_peaks: int = 2
    peak_prominence: float = 0.10
    history: int = 8

    def __post_init__(self) -> None:
        positive_fields(self)
        if self.min_period_s >= self.max_period_s or self.min_pulse_pa >= self.max_pulse_pa:
            raise ParameterError('BeatConfig: each minimum must be below its maximum')


@dataclass(frozen=True)
class Beat:
    """One beat, from its foot to the next.

    Attributes
    ----------
    number : int
        Beats since the stream began, valid or not (0-based).
    onset : Onset
        Its foot.
    end_index : float
        The next beat's foot, fractional sample index.
    duration_s : float
    systolic_pa, diastolic_pa, pulse_pa : float
        Maximum of the beat, end-diastolic minimum at its foot (within 0.1 s before to
        0.05 s after) and their difference (Pa); NaN for a beat too short to measure.
    valid : bool
        False when a plausibility rule failed; ``reason`` says which.
    reason : str
    """

    number: int
    onset: Onset
    end_index: float
    duration_s: float
    systolic_pa: float
    diastolic_pa: float
    pulse_pa: float
    valid: bool = True
    reason: str = ''


class BeatSegmenter:
    """Streaming beat segmentation of a pressure signal (Pa) at ``sample_rate`` Hz.

    :meth:`process` each chunk, :meth:`flush` at the end; both return the beats (valid or
    not) and the flagged spans of bad samples that became final, in order.
    """

    def __init__(
        self,
        sample_rate: float,
        config: BeatConfig = BeatConfig(),
        onset_config: OnsetConfig = OnsetConfig(),
    ) -> None:
        self.config = config
        self.sample_rate = float(sample_rate)
        self._pre = round(0.1 * self.sample_rate)  # end-diastole is sought this far back
        self._onsets = OnsetDetector(sample_rate, onset_config)
        self.reset()

    @property
    def latency_s(self) -> float:
        """Worst-case delay from a beat's end to its emission (s): the onset look-ahead."""
        return self._onsets.latency_s

    @property
    def pending_from(self) -> int:
        """No beat reported from now on starts before this sample index."""
        if self._pending is not None:
            return math.floor(self._pending.index)
        return self._onsets.pending_from

    def reset(self) -> None:
        """Forget the stream."""
        self._onsets.reset()
        self._buf = np.empty(0)  # raw pressure from _buf_base on
        self._buf_base = 0
        self._pending: Onset | None = None
        self._periods: list[float] = []
        self._count = 0

    def process(self, p0: np.ndarray) -> tuple[list[Beat], list[FlaggedSpan]]:
        """Feed a chunk of pressure samples (Pa, shape (n,)); return what became final."""
        x = np.asarray(p0, dtype=np.float64).ravel()
        self._buf = np.concatenate((self._buf, x))
        return self._take(*self._onsets.process(x))

    def flush(self) -> tuple[list[Beat], list[FlaggedSpan]]:
        """End of stream. The last onset has no successor, so it starts no beat."""
        beats, spans = self._take(*self._onsets.flush())
        self._pending = None
        return beats, spans

    def _take(
        self, onsets: list[Onset], spans: list[FlaggedSpan]
    ) -> tuple[list[Beat], list[FlaggedSpan]]:
        beats: list[Beat] = []
        out_spans: list[FlaggedSpan] = list(spans)
        events = sorted(
            [(o.index, 0, o) for o in onsets] + [(s.start, 1, s) for s in spans],
            key=lambda e: (e[0], e[1]),
        )
        for _, kind, item in events:
            if kind == 1:  # a bad span: the pending onset starts no beat
                self._pending = None
                continue
            if self._pending is not None:
                beats.append(self._judge(self._pending, item))
            self._pending = item
        # keep raw samples from the pending onset on, and from where the next onset can lie
        keep = self._onsets.pending_from - self._pre
        if self._pending is not None:
            keep = min(keep, self._pending.sample_index - self._pre)
        drop = max(0, keep - self._buf_base)
        if drop:
            self._buf = self._buf[drop:]
            self._buf_base += drop
        out_spans.sort(key=lambda s: (s.start, s.stop))
        return beats, out_spans

    def _judge(self, onset: Onset, nxt: Onset) -> Beat:
        cfg, fs, b = self.config, self.sample_rate, self._buf_base
        period = (nxt.index - onset.index) / fs
        seg = self._buf[onset.sample_index - b : nxt.sample_index - b]
        number = self._count
        self._count += 1
        if seg.size < 3:
            return Beat(
                number,
                onset,
                nxt.index,
                period,
                math.nan,
                math.nan,
                math.nan,
                False,
                'beat too short',
            )
        around = self._buf[
            max(0, onset.sample_index - self._pre - b) : onset.sample_index + self._pre // 2 - b
        ]
        diastolic = float(around.min())  # end-diastolic minimum at the foot
        systolic = float(seg.max())
        pulse = systolic - diastolic
        median = _median(self._periods) if self._periods else None
        reason = ''
        if not cfg.min_period_s <= period <= cfg.max_period_s:
            reason = (
                f'beat duration {period:.2f} s outside {cfg.min_period_s:g}-{cfg.max_period_s:g} s'
            )
        elif median is not None and abs(period - median) > cfg.max_period_change * median:
            reason = (
                f'beat duration {period:.2f} s differs from the recent '
                f'{median:.2f} s by more than {cfg.max_period_change:.0%}'
            )
        elif not cfg.min_pulse_pa <= pulse <= cfg.max_pulse_pa:
            reason = (
                f'pulse pressure {pulse / MMHG:.0f} mmHg outside '
                f'{cfg.min_pulse_pa / MMHG:.0f}-{cfg.max_pulse_pa / MMHG:.0f} mmHg'
            )
        else:
            n = min(seg.size - (1 - seg.size % 2), max(5, round(0.04 * fs) | 1))
            smooth = savgol(seg, n, 2) if n >= 5 else seg
            peaks, _ = signal.find_peaks(smooth, prominence=cfg.peak_prominence * pulse)
            if peaks.size > cfg.max_peaks:
                reason = f'{peaks.size} pressure peaks in one beat (oscillation or noise)'
        if not reason:
            self._periods = (self._periods + [period])[-cfg.history :]
        return Beat(
            number, onset, nxt.index, period, systolic, diastolic, pulse, not reason, reason
        )


def segment_beats(
    p0: np.ndarray,
    sample_rate: float,
    config: BeatConfig = BeatConfig(),
    onset_config: OnsetConfig = OnsetConfig(),
) -> tuple[list[Beat], list[FlaggedSpan]]:
    """Beats and flagged spans of a whole pressure signal (Pa, shape (n,)) in one call."""
    seg = BeatSegmenter(sample_rate, config, onset_config)
    beats, spans = seg.process(p0)
    more, more_spans = seg.flush()
    return beats + more, spans + more_spans
