"""Measured-like recordings: the model's own limb BCG with what real sensors add, and the truth.

`make_measured_like` simulates a subject (`bcg_nodes.core.subject.simulate`: ejection ->
aortic pressures P0, P1, P2 with exact beat onsets), runs the model on it
(`bcg_nodes.core.pipeline.run_model`, with the body parameters asked for) and adds, per
sensor channel, what a modified weighing scale or a wrist accelerometer records besides the
heartbeat (`SensorNoise`):

* respiration: a breathing wave (fundamental plus a 20 % second harmonic, peak-to-peak
  ``respiration_pp``) at the respiratory rate of the beat schedule's `Variability` (the one
  that drives the sinus arrhythmia and the BP swing) unless a rate is given;
* drift: low-frequency noise with a power spectrum ``1 / f**drift_exponent`` (1: flicker,
  2: random walk) below 0.3 Hz, RMS ``drift_rms``;
* white sensor noise, by SNR (``10 log10(var(clean BCG) / var(noise))``, dB) or SD;
* movement bursts: Poisson arrivals (``movement_rate_per_min``), each a band-limited
  (0.5-10 Hz) noise burst under a Tukey window, ``movement_duration_s`` long, peak-to-peak
  ``movement_amplitude``, with a posture step (the baseline moves by up to half that across
  the burst and stays); each is a `FlaggedSpan` with reason ``'movement'`` (channel
  ``'all'``: scale and wrist; the ECG is left undisturbed);
* beat-to-beat amplitude variability: the force BCG is multiplied by a smooth gain that
  takes ``1 + amplitude_resp sin(respiration) + amplitude_sd z_k`` at each beat onset
  (PCHIP between onsets), so the BCG amplitude breathes by a few per cent (Inan et al.,
  "Ballistocardiography and seismocardiography: a review of recent advances", IEEE J Biomed
  Health Inform 19(4):1414, 2015, review the respiratory modulation of the BCG);
* quantisation: raw ADC counts ``round(x / gain) + offset_counts``, clipped to ``bits``.

Levels are relative to the channel's BCG peak-to-peak (the median per-beat range of the
noise-free signal) unless ``SensorNoise.absolute`` (then in the channel's SI unit: m for the
scale, m/s^2 for the wrist; give one `SensorNoise` per channel).

Besides the BCG the recording has an ECG (V) made of P, Q, R, S and T Gaussian waves placed
by the phase of each RR interval, as the z-equation of McSharry, Clifford, Tarassenko and
Smith, "A dynamical model for generating synthetic electrocardiogram signals", IEEE Trans
Biomed Eng 50(3):289-294, 2003, integrated at the beat's angular speed (their Table 1
angles, widths and weights, the widths and P/Q/S/T angles scaled with the mean heart rate
as they do); each R peak precedes its beat onset (the foot of P0, ejection onset) by a
pre-ejection period drawn in 60-110 ms that varies slightly from beat to beat (the resting
PEP of adults; Lewis, Rittgers, Forester and Boudoulas, "A critical review of the systolic
time intervals", Circulation 56(2):146-158, 1977). A
wrist accelerometer's three axes are given too: the head-to-foot signal along a known unit
vector, gravity (default orthogonal to it) and cross-axis noise, so that projecting on the
axis gives back the one-axis signal exactly.

The truth (`MeasuredLike`): the body parameters used, the exact onsets, R peaks and PEPs,
and the I/J/K (scale) and J/K/L (wrist) waves of the noise-free BCG found by
`bcg_nodes.core.waves.detect_waves` on the exact onsets (the detector
`bcg_nodes.core.analysis.analyse` runs). The model runs 5 s before the record (the body's
slowest mode has decayed to 1e-4 of its start) and 2.5 s after it, so the record is in steady
state from its first sample and the last beat has its end.

`to_csv_columns` / `write_csv` write a recording as a plain CSV (units in the header).

Conventions: SI everywhere (m, m/s^2, N, Pa, V, s), sample indices from the record's first
sample (fractional where a time is exact).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import interpolate, signal

from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.checks import RngLike, generator, in_range
from bcg_nodes.core.errors import ParameterError
from bcg_nodes.core.pipeline import ModelParams, run_model
from bcg_nodes.core.schedule import Variability, sample_count
from bcg_nodes.core.spans import FlaggedSpan
from bcg_nodes.core.streaming import simulate as body_response
from bcg_nodes.core.subject import FittedSubject, Subject, fit_subject, simulate
from bcg_nodes.core.units import pa_to_mmhg
from bcg_nodes.core.waves import SCALE, WRIST, SignalResult, SignalSpec, detect_waves

__all__ = [
    'CHANNELS',
    'CLEAN',
    'GRAVITY',
    'MODERATE',
    'MOVEMENT',
    'NOISELESS',
    'NOISY',
    'EcgSpec',
    'MeasuredLike',
    'SensorNoise',
    'make_measured_like',
    'to_csv_columns',
    'write_csv',
]

CHANNELS: tuple[str, ...] = ('scale', 'wrist')
"""The BCG sensor channels: scale displacement (m) and wrist acceleration (m/s^2)."""

GRAVITY = 9.80665
"""Standard gravity, m/s^2 (1 g)."""

_PRE_S = 5.0  # s of model before the record (steady state)
_POST_S = 2.5  # s after it (the last beat's end, the next beats' R peaks)
_DRIFT_CORNER = 0.3  # Hz: drift lives below this
_MOVEMENT_BAND = (0.5, 10.0)  # Hz
_SI_UNITS = {'scale': 'm', 'wrist': 'm/s^2'}
_SPECS: dict[str, SignalSpec] = {'scale': SCALE, 'wrist': WRIST}
_THETA = np.linspace(0.0, 2 * math.pi, 100_001)
_BREATH_PP = float(np.ptp(np.sin(_THETA) + 0.2 * np.sin(2 * _THETA + 0.5)))


@dataclass(frozen=True)
class SensorNoise:
    """What a sensor adds to the BCG; levels in BCG peak-to-peak units unless ``absolute``.

    Parameters
    ----------
    respiration_pp : float
        Peak-to-peak of the breathing wave (x BCG p-p, or m / m/s^2 if absolute).
    respiration_rate : float or None
        Breathing rate, Hz (0.05-1); None: the `Variability`'s ``resp_rate`` and phase.
    drift_rms : float
        RMS of the low-frequency drift (below 0.3 Hz).
    drift_exponent : float
        Drift spectrum ``1 / f**exponent``, 0-3 (1: 1/f, 2: random walk).
    snr_db : float or None
        White-noise SNR, dB: ``10 log10(var(clean BCG) / noise_sd**2)``. Not with white_sd.
    white_sd : float
        White-noise SD instead of an SNR.
    cross_axis_sd : float or None
        SD of the wrist's cross-axis noise (three-axis signal only); None: the white SD.
    movement_rate_per_min : float
        Mean number of movement bursts per minute (Poisson).
    movement_duration_s : (float, float)
        Range of burst durations, s (uniform).
    movement_amplitude : float
        Peak-to-peak of a burst's noise (x BCG p-p, or SI if absolute).
    amplitude_resp : float
        Respiratory modulation of the beat amplitude, fraction (e.g. 0.03 = +-3 %).
    amplitude_sd : float
        Random beat-to-beat amplitude scatter, fraction (SD).
    gain : float or None
        ADC resolution: signal per count (x BCG p-p, or m / m/s^2 per count if absolute);
        None: no counts.
    bits : int
        ADC word length, 2-32 (counts are clipped to its signed range).
    offset_counts : int
        Counts at zero signal (e.g. a load cell's static weight).
    absolute : bool
        Levels in the channel's SI unit instead of its BCG peak-to-peak.
    """

    respiration_pp: float = 0.0
    respiration_rate: float | None = None
    drift_rms: float = 0.0
    drift_exponent: float = 1.0
    snr_db: float | None = None
    white_sd: float = 0.0
    cross_axis_sd: float | None = None
    movement_rate_per_min: float = 0.0
    movement_duration_s: tuple[float, float] = (1.0, 3.0)
    movement_amplitude: float = 0.0
    amplitude_resp: float = 0.0
    amplitude_sd: float = 0.0
    gain: float | None = None
    bits: int = 24
    offset_counts: int = 0
    absolute: bool = False

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name in (
            'respiration_pp',
            'drift_rms',
            'white_sd',
            'movement_rate_per_min',
            'movement_amplitude',
            'amplitude_sd',
        ):
            in_range(f'{owner}.{name}', getattr(self, name), 0.0, math.inf)
        in_range(f'{owner}.drift_exponent', self.drift_exponent, 0.0, 3.0)
        in_range(f'{owner}.amplitude_resp', self.amplitude_resp, 0.0, 0.5)
        in_range(f'{owner}.amplitude_sd', self.amplitude_sd, 0.0, 0.2)
        if self.respiration_rate is not None:
            in_range(f'{owner}.respiration_rate', self.respiration_rate, 0.05, 1.0, 'Hz')
        if self.snr_db is not None:
            in_range(f'{owner}.snr_db', self.snr_db, -20.0, 120.0, 'dB')
            if self.white_sd > 0:
                raise ParameterError(f'{owner}: give snr_db or white_sd, not both')
        if self.cross_axis_sd is not None:
            in_range(f'{owner}.cross_axis_sd', self.cross_axis_sd, 0.0, math.inf)
        lo, hi = (float(v) for v in self.movement_duration_s)
        if not 0.05 <= lo <= hi <= 60.0:
            raise ParameterError(
                f'{owner}.movement_duration_s = ({lo:g}, {hi:g}) s must have '
                '0.05 <= low <= high <= 60'
            )
        object.__setattr__(self, 'movement_duration_s', (lo, hi))
        if self.gain is not None:
            in_range(f'{owner}.gain', self.gain, 1e-300, math.inf)
        if (
            isinstance(self.bits, bool)
            or not isinstance(self.bits, int)
            or not 2 <= self.bits <= 32
        ):
            raise ParameterError(f'{owner}.bits = {self.bits!r} must be an integer in 2-32')
        if not isinstance(self.offset_counts, int) or isinstance(self.offset_counts, bool):
            raise ParameterError(f'{owner}.offset_counts = {self.offset_counts!r} must be an int')

    def shared(self) -> tuple[float, float, float, tuple[float, float], float | None]:
        """The fields that are the subject's, not a sensor's: one value for every channel
        (amplitude variability, movement timing, respiration rate)."""
        return (
            self.amplitude_resp,
            self.amplitude_sd,
            self.movement_rate_per_min,
            self.movement_duration_s,
            self.respiration_rate,
        )


NOISELESS = SensorNoise()
"""Nothing added: the measured signals are the model's."""

CLEAN = SensorNoise(respiration_pp=0.5, drift_rms=0.05, snr_db=30.0, amplitude_resp=0.01, gain=1e-3)
"""A good recording: 30 dB, half a BCG of breathing, +-1 % amplitude, 1000 counts per BCG."""

MODERATE = SensorNoise(
    respiration_pp=2.0,
    drift_rms=0.3,
    snr_db=15.0,
    amplitude_resp=0.03,
    amplitude_sd=0.02,
    gain=1e-3,
)
"""A usual one: 15 dB, breathing twice the BCG, drift 0.3 BCG, +-3 % and 2 % amplitude."""

NOISY = SensorNoise(
    respiration_pp=3.0,
    drift_rms=0.6,
    snr_db=6.0,
    amplitude_resp=0.05,
    amplitude_sd=0.04,
    gain=1e-2,
)
"""A poor one: 6 dB, breathing 3 BCG, drift 0.6 BCG, 100 counts per BCG."""

MOVEMENT = dataclasses.replace(
    MODERATE, movement_rate_per_min=2.0, movement_duration_s=(1.0, 4.0), movement_amplitude=10.0
)
"""MODERATE with 2 movement bursts a minute, 1-4 s long, 10 BCG peak-to-peak."""


@dataclass(frozen=True)
class EcgSpec:
    """The synthetic ECG (McSharry et al. 2003 waves) and its timing against the onsets.

    Parameters
    ----------
    r_amplitude : float
        Weight of the R wave, V (the R peak's height above the baseline).
    pep_s : float or None
        Mean pre-ejection period (R peak to beat onset), s; None: drawn uniformly in
        ``pep_range_s``.
    pep_range_s : (float, float)
        Where a drawn mean PEP lies, s.
    pep_sd_s : float
        Beat-to-beat SD of the PEP, s.
    noise_sd : float
        White noise, V.
    baseline_pp : float
        Respiratory baseline wander, peak-to-peak, V.
    """

    r_amplitude: float = 1.0e-3
    pep_s: float | None = None
    pep_range_s: tuple[float, float] = (0.060, 0.110)
    pep_sd_s: float = 0.002
    noise_sd: float = 10e-6
    baseline_pp: float = 0.1e-3

    def __post_init__(self) -> None:
        owner = type(self).__name__
        in_range(f'{owner}.r_amplitude', self.r_amplitude, 1e-6, 0.1, 'V')
        if self.pep_s is not None:
            in_range(f'{owner}.pep_s', self.pep_s, 0.02, 0.2, 's')
        lo, hi = (float(v) for v in self.pep_range_s)
        if not 0.02 <= lo <= hi <= 0.2:
            raise ParameterError(f'{owner}.pep_range_s = ({lo:g}, {hi:g}) s must lie in 0.02-0.2')
        object.__setattr__(self, 'pep_range_s', (lo, hi))
        in_range(f'{owner}.pep_sd_s', self.pep_sd_s, 0.0, 0.02, 's')
        in_range(f'{owner}.noise_sd', self.noise_sd, 0.0, 0.1, 'V')
        in_range(f'{owner}.baseline_pp', self.baseline_pp, 0.0, 0.1, 'V')


# McSharry et al. 2003, Table 1: P, Q, R, S, T angle (rad), weight a_i, width b_i (rad)
_ECG_THETA = np.array([-math.pi / 3, -math.pi / 12, 0.0, math.pi / 12, math.pi / 2])
_ECG_A = np.array([1.2, -5.0, 30.0, -7.5, 0.75])
_ECG_B = np.array([0.25, 0.1, 0.1, 0.1, 0.4])


@dataclass(frozen=True, eq=False)
class MeasuredLike:
    """A measured-like recording and its truth; arrays of shape (n,) unless said.

    Attributes
    ----------
    fs : float
        Sample rate, Hz; sample i is at ``i / fs`` s.
    scale_displacement : ndarray
        Scale displacement x5 as measured, m (before quantisation).
    scale_force : ndarray
        The force a load cell in the scale measures, N: ``k5 * scale_displacement`` (the
        scale spring's deflection times its stiffness, Table 1 k5; the ground damper c5 is
        not in the cell's elastic element).
    wrist_acceleration : ndarray
        Wrist acceleration along the head-to-foot axis as measured, m/s^2 (positive headward);
        ``= wrist_acceleration_xyz @ head_to_foot_axis``.
    wrist_acceleration_xyz : ndarray, shape (n, 3)
        A three-axis accelerometer: ``wrist_acceleration`` (less gravity's part) along the
        axis, plus gravity and cross-axis noise orthogonal to it, m/s^2.
    head_to_foot_axis, gravity : ndarray, shape (3,)
        The axis (unit vector, sensor frame, pointing headward) and the gravity vector, m/s^2.
    ecg : ndarray
        ECG, V.
    p0, p1, p2 : ndarray
        The aortic pressures that drove the model, Pa.
    force : ndarray
        The force BCG on m1 after the amplitude variability, N.
    clean_scale_displacement, clean_wrist_acceleration : ndarray
        The model's noise-free BCG (the response to ``force``), m and m/s^2.
    components : mapping
        ``components[channel][name]`` for channel 'scale' / 'wrist' and name 'respiration',
        'drift', 'white', 'movement': what was added (SI); measured = clean + their sum.
    counts : mapping
        Raw ADC counts (int64) per channel that has a gain.
    gains : mapping
        Signal per count, SI (m, m/s^2; 'scale_force': N), per channel that has counts.
    bcg_pp : mapping
        The channel's BCG peak-to-peak the relative levels refer to (median per beat), SI.
    noise : mapping
        The `SensorNoise` of each channel.
    ecg_spec : EcgSpec
    body : BodyParams
        The body parameters the model ran with.
    subject : FittedSubject
    variability : Variability
    onsets : ndarray, shape (K,)
        Exact beat onsets inside the record, fractional sample indices.
    pep : ndarray, shape (K,)
        Pre-ejection period of each of those beats, s.
    r_peaks : ndarray, shape (K,)
        Their R peaks, fractional sample indices (``onsets - pep * fs``; may be < 0).
    ecg_r_peak_indices : ndarray of int
        Every R peak inside the record (also of beats whose onset comes after it), samples.
    scale_waves, wrist_waves : tuple of SignalResult, length K
        The waves of the noise-free BCG in each beat (a beat without its end: all missing).
    movement : tuple of FlaggedSpan
        The movement bursts (reason ``'movement'``, channel ``'all'``).
    """

    fs: float
    scale_displacement: np.ndarray
    scale_force: np.ndarray
    wrist_acceleration: np.ndarray
    wrist_acceleration_xyz: np.ndarray
    head_to_foot_axis: np.ndarray
    gravity: np.ndarray
    ecg: np.ndarray
    p0: np.ndarray
    p1: np.ndarray
    p2: np.ndarray
    force: np.ndarray
    clean_scale_displacement: np.ndarray
    clean_wrist_acceleration: np.ndarray
    components: Mapping[str, Mapping[str, np.ndarray]]
    counts: Mapping[str, np.ndarray]
    gains: Mapping[str, float]
    bcg_pp: Mapping[str, float]
    noise: Mapping[str, SensorNoise]
    ecg_spec: EcgSpec
    body: BodyParams
    subject: FittedSubject
    variability: Variability
    onsets: np.ndarray
    pep: np.ndarray
    r_peaks: np.ndarray
    ecg_r_peak_indices: np.ndarray
    scale_waves: tuple[SignalResult, ...]
    wrist_waves: tuple[SignalResult, ...]
    movement: tuple[FlaggedSpan, ...]

    @property
    def n_samples(self) -> int:
        """Samples in the record, n."""
        return self.scale_displacement.size

    @property
    def time(self) -> np.ndarray:
        """Sample times, s, shape (n,)."""
        return np.arange(self.n_samples) / self.fs

    @property
    def onset_indices(self) -> np.ndarray:
        """Beat onsets rounded to samples (int), shape (K,)."""
        return np.minimum(np.round(self.onsets).astype(np.int64), self.n_samples - 1)

    def wave_indices(self, channel: str, label: str) -> np.ndarray:
        """Fractional sample index of wave ``label`` in each beat of ``channel`` ('scale' or
        'wrist'), NaN where it is missing; shape (K,)."""
        waves = {'scale': self.scale_waves, 'wrist': self.wrist_waves}[channel]
        t = np.array([w.wave(label).time_after_onset for w in waves], dtype=float)
        return self.onsets + t * self.fs

    @property
    def scale_j(self) -> np.ndarray:
        """True J of the scale BCG, fractional sample indices (NaN: missing), shape (K,)."""
        return self.wave_indices('scale', 'J')

    @property
    def wrist_j(self) -> np.ndarray:
        """True J of the wrist BCG, fractional sample indices (NaN: missing), shape (K,)."""
        return self.wave_indices('wrist', 'J')

    def measured(self, channel: str) -> np.ndarray:
        """The measured signal of a channel ('scale' or 'wrist'), SI."""
        return {'scale': self.scale_displacement, 'wrist': self.wrist_acceleration}[channel]

    def clean(self, channel: str) -> np.ndarray:
        """The noise-free signal of a channel ('scale' or 'wrist'), SI."""
        return {'scale': self.clean_scale_displacement, 'wrist': self.clean_wrist_acceleration}[
            channel
        ]

    def describe(self) -> dict[str, Any]:
        """What was made, JSON-able: sensors (levels as given, gains and p-p in SI), the
        ECG's mean PEP, the body parameters, the subject's mean levels and the bursts."""
        subj = self.subject.subject
        return {
            'fs_hz': self.fs,
            'duration_s': self.n_samples / self.fs,
            'beats': int(self.onsets.size),
            'heart_rate_bpm': subj.heart_rate_bpm,
            'sbp_mmhg': float(pa_to_mmhg(subj.sbp)),
            'dbp_mmhg': float(pa_to_mmhg(subj.dbp)),
            'sensors': {
                ch: {
                    **dataclasses.asdict(self.noise[ch]),
                    'unit': _SI_UNITS[ch],
                    'bcg_pp': self.bcg_pp[ch],
                    'gain_per_count': self.gains.get(ch),
                }
                for ch in CHANNELS
            },
            'pep_mean_s': float(np.mean(self.pep)) if self.pep.size else None,
            'body': self.body.as_dict(),
            'head_to_foot_axis': self.head_to_foot_axis.tolist(),
            'gravity_m_s2': self.gravity.tolist(),
            'movement': [
                {'start': s.start, 'stop': s.stop, 'reason': s.reason} for s in self.movement
            ],
        }


@functools.cache
def _fitted(subject: Subject) -> FittedSubject:
    """`fit_subject`, once per subject (frozen, hashable) in a process."""
    return fit_subject(subject)


def _channel_noise(noise: SensorNoise | Mapping[str, SensorNoise]) -> dict[str, SensorNoise]:
    if isinstance(noise, SensorNoise):
        return dict.fromkeys(CHANNELS, noise)
    if not isinstance(noise, Mapping) or set(noise) != set(CHANNELS):
        raise ParameterError(
            f'noise must be a SensorNoise or a mapping with keys {list(CHANNELS)}, got {noise!r}'
        )
    out = {ch: noise[ch] for ch in CHANNELS}
    if not all(isinstance(n, SensorNoise) for n in out.values()):
        raise ParameterError('noise: every channel needs a SensorNoise')
    if out['scale'].shared() != out['wrist'].shared():
        raise ParameterError(
            'noise: the channels must agree on amplitude_resp, amplitude_sd, '
            'movement_rate_per_min, movement_duration_s and respiration_rate (the subject '
            'breathes and moves once for both sensors)'
        )
    return out


def _spread_body(body: BodyParams, spread: float, rng: np.random.Generator) -> BodyParams:
    """Every parameter times ``exp(spread * z)``, z standard normal (log-normal scatter)."""
    if spread == 0.0:
        return body
    values = body.as_dict()
    z = rng.standard_normal(len(values))
    return body.replace(**{k: v * math.exp(spread * zk) for (k, v), zk in zip(values.items(), z)})


def _unit(v: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
        raise ParameterError(f'{name} must be a finite, non-zero 3-vector, got {v!r}')
    return a / np.linalg.norm(a)


def _orthogonal_unit(u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    v = rng.standard_normal(3)
    v -= (v @ u) * u
    return v / np.linalg.norm(v)


def _breathing(t: np.ndarray, rate: float, phase: float) -> np.ndarray:
    """Unit peak-to-peak breathing wave: fundamental plus a 20 % second harmonic."""
    theta = 2 * math.pi * rate * t + phase
    return (np.sin(theta) + 0.2 * np.sin(2 * theta + 0.5)) / _BREATH_PP


def _drift(n: int, fs: float, exponent: float, rng: np.random.Generator) -> np.ndarray:
    """Unit-RMS low-frequency noise: spectrum ``1 / f**exponent`` below the corner."""
    f = np.fft.rfftfreq(n, 1.0 / fs)
    spec = rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)
    shape = np.zeros_like(f)
    f_pos = f[1:]
    shape[1:] = f_pos ** (-exponent / 2) / np.sqrt(1 + (f_pos / _DRIFT_CORNER) ** 8)
    x = np.fft.irfft(spec * shape, n)
    x -= x.mean()
    rms = float(np.sqrt(np.mean(x**2)))
    return x / rms if rms > 0 else x


def _bursts(
    n: int, fs: float, noise: SensorNoise, rng: np.random.Generator
) -> list[tuple[int, int, np.ndarray, float]]:
    """Non-overlapping bursts: (start, stop, unit p-p windowed band noise, step fraction)."""
    if noise.movement_rate_per_min == 0 or noise.movement_amplitude == 0:
        return []
    count = rng.poisson(noise.movement_rate_per_min * n / fs / 60.0)
    starts = np.sort(rng.uniform(0, n, count)).astype(np.int64)
    durations = rng.uniform(*noise.movement_duration_s, count)
    sos = signal.butter(4, _MOVEMENT_BAND, btype='bandpass', fs=fs, output='sos')
    out: list[tuple[int, int, np.ndarray, float]] = []
    stop_prev = 0
    for start, dur in zip(starts, durations):
        length = max(int(round(dur * fs)), 8)
        white = rng.standard_normal(length + int(2 * fs))
        shape = rng.uniform(-0.5, 0.5)  # drawn for every burst: the draws do not depend on n
        start = int(start)
        stop = min(start + length, n)
        if start < stop_prev or stop - start < 8:
            continue
        band = signal.sosfiltfilt(sos, white)[int(fs) : int(fs) + stop - start]
        burst = band * signal.windows.tukey(stop - start, 0.3)
        out.append((start, stop, burst / np.ptp(burst), shape))
        stop_prev = stop
    return out


def _amplitude_gain(
    t: np.ndarray, onset_times: np.ndarray, noise: SensorNoise, rate: float, phase: float, rng
) -> np.ndarray:
    """The force's slow gain: ``1 + amplitude_resp sin + amplitude_sd z`` at each onset."""
    z = rng.standard_normal(onset_times.size)
    if noise.amplitude_resp == 0 and noise.amplitude_sd == 0:
        return np.ones_like(t)
    g = (
        1.0
        + noise.amplitude_resp * np.sin(2 * math.pi * rate * onset_times + phase)
        + noise.amplitude_sd * np.clip(z, -3, 3)
    )
    if onset_times.size < 2:
        return np.full_like(t, g[0] if g.size else 1.0)
    return interpolate.PchipInterpolator(onset_times, g, extrapolate=False)(
        np.clip(t, onset_times[0], onset_times[-1])
    )


def _ecg_waves(t: np.ndarray, r_times: np.ndarray, r_amplitude: float) -> np.ndarray:
    """P, Q, R, S, T Gaussians of each beat (McSharry et al. 2003), R at ``r_times`` (s)."""
    rr = np.diff(r_times)
    rr = np.append(rr, rr[-1]) if rr.size else np.array([1.0])
    hrfact = math.sqrt(1.0 / float(np.mean(rr)))  # sqrt(mean HR / 60 bpm)
    angle = _ECG_THETA * np.array([math.sqrt(hrfact), hrfact, 1.0, hrfact, math.sqrt(hrfact)])
    width = _ECG_B * hrfact
    weight = _ECG_A * _ECG_B**2 / (_ECG_A[2] * _ECG_B[2] ** 2) * r_amplitude
    fs = 1.0 / (t[1] - t[0])
    x = np.zeros_like(t)
    for r, period in zip(r_times, rr):
        scale = period / (2 * math.pi)
        lo = max(int(math.floor((r - 0.6 * period - t[0]) * fs)), 0)
        hi = min(int(math.ceil((r + 0.6 * period - t[0]) * fs)), t.size)
        if hi <= lo:
            continue
        tt = t[lo:hi, None] - (r + angle * scale)
        x[lo:hi] += np.exp(-0.5 * (tt / (width * scale)) ** 2) @ weight
    return x


def _quantise(x: np.ndarray, gain: float, bits: int, offset: int) -> np.ndarray:
    lo, hi = -(2 ** (bits - 1)), 2 ** (bits - 1) - 1
    return np.clip(np.round(x / gain) + offset, lo, hi).astype(np.int64)


def make_measured_like(
    duration_s: float,
    fs: float,
    *,
    subject: Subject | FittedSubject | None = None,
    body: BodyParams | None = None,
    body_spread: float = 0.0,
    noise: SensorNoise | Mapping[str, SensorNoise] = MODERATE,
    variability: Variability | None = None,
    ecg: EcgSpec = EcgSpec(),
    axis: Sequence[float] | np.ndarray | None = None,
    gravity: Sequence[float] | np.ndarray | None = None,
    rng: RngLike = None,
) -> MeasuredLike:
    """A measured-like recording of a subject on a scale with a wrist accelerometer and ECG.

    Parameters
    ----------
    duration_s : float
        Length, s.
    fs : float
        Sample rate, Hz (100-10 000).
    subject : Subject or FittedSubject, optional
        The haemodynamics (e.g. one of `bcg_nodes.core.cohort.generate_cohort`); default
        ``Subject()`` (70 bpm, 120/70 mmHg, PWV 8 m/s).
    body : BodyParams, optional
        Body parameters (default Table 1); used exactly when ``body_spread`` is 0.
    body_spread : float
        Relative log-normal scatter of all 17 body parameters (each times ``exp(s z)``).
    noise : SensorNoise or mapping 'scale' / 'wrist' -> SensorNoise
        What the sensors add (default `MODERATE`, on both).
    variability : Variability, optional
        Beat-to-beat variability of the beats (default `Variability.typical`).
    ecg : EcgSpec
        The ECG and its pre-ejection period.
    axis : 3-vector, optional
        The head-to-foot axis in the accelerometer's frame (normalised); default drawn.
    gravity : 3-vector, optional
        Gravity in the accelerometer's frame, m/s^2; default 1 g orthogonal to the axis,
        direction drawn.
    rng : Generator, int or None
        Random source; the same seed gives the same recording. Independent streams serve
        the beats, the body, the ECG, the amplitude, the bursts and each sensor, so changing
        the noise leaves the beats and the body unchanged.

    Returns
    -------
    MeasuredLike
    """
    n = sample_count(fs, duration_s)
    in_range('body_spread', body_spread, 0.0, 1.0)
    noises = _channel_noise(noise)
    variability = Variability.typical() if variability is None else variability
    streams = dict(
        zip(
            ('beats', 'onset', 'body', 'ecg', 'amplitude', 'movement', 'axis', *CHANNELS),
            generator(rng).spawn(9),
        )
    )
    body = _spread_body(BodyParams() if body is None else body, body_spread, streams['body'])
    if subject is None:
        subject = Subject()
    fitted = subject if isinstance(subject, FittedSubject) else _fitted(subject)
    period = 60.0 / fitted.subject.heart_rate_bpm

    n_pre, n_post = int(round(_PRE_S * fs)), int(round(_POST_S * fs))
    waves = simulate(
        fitted,
        fs,
        (n_pre + n + n_post) / fs,
        variability=variability,
        rng=streams['beats'],
        first_onset=float(streams['onset'].uniform(0.1, 0.9)) * period,
        start_time=-n_pre / fs,
    )
    p0, p1, p2 = (np.asarray(p)[: n_pre + n + n_post] for p in (waves.p0, waves.p1, waves.p2))
    t_ext = (np.arange(p0.size) - n_pre) / fs
    all_onsets = np.asarray(waves.onset_times, dtype=float)

    shared = noises['scale']
    rate = variability.resp_rate if shared.respiration_rate is None else shared.respiration_rate
    phase = variability.resp_phase
    sim = run_model(p0, p1, p2, fs, ModelParams(body=body))
    gain_t = _amplitude_gain(t_ext, all_onsets, shared, rate, phase, streams['amplitude'])
    force = sim.force * gain_t
    if np.all(gain_t == 1.0):
        clean_ext = {'scale': sim.scale_displacement, 'wrist': sim.wrist_acceleration}
    else:
        limb = body_response(force, fs, body)
        clean_ext = {'scale': limb.x5, 'wrist': limb.a2}

    inside = (all_onsets >= 0) & (all_onsets < n / fs)
    onset_times = all_onsets[inside]
    next_onsets = np.append(all_onsets, np.nan)[1:][inside]
    truth = {
        ch: tuple(
            detect_waves(
                clean_ext[ch],
                fs,
                (t0 * fs + n_pre),
                _SPECS[ch],
                end=(t1 * fs + n_pre) if np.isfinite(t1) else float(n_pre + n - 1),
            )
            for t0, t1 in zip(onset_times, next_onsets)
        )
        for ch in CHANNELS
    }
    record = slice(n_pre, n_pre + n)
    clean = {ch: np.array(clean_ext[ch][record]) for ch in CHANNELS}
    bcg_pp = {ch: _beat_pp(clean[ch], onset_times * fs) for ch in CHANNELS}

    t = np.arange(n) / fs
    breathing = _breathing(t, rate, phase)
    bursts = _bursts(n, fs, shared, streams['movement'])
    components: dict[str, dict[str, np.ndarray]] = {}
    counts: dict[str, np.ndarray] = {}
    gains: dict[str, float] = {}
    measured: dict[str, np.ndarray] = {}
    white_sd: dict[str, float] = {}
    for ch in CHANNELS:
        nz, rng_ch = noises[ch], streams[ch]
        ref = 1.0 if nz.absolute else bcg_pp[ch]
        sd = (
            float(np.std(clean[ch])) / 10 ** (nz.snr_db / 20)
            if nz.snr_db is not None
            else nz.white_sd * ref
        )
        white_sd[ch] = sd
        move = np.zeros(n)
        for start, stop, burst, step in bursts:
            amp = nz.movement_amplitude * ref
            move[start:stop] += amp * burst
            ramp = 0.5 - 0.5 * np.cos(np.linspace(0.0, math.pi, stop - start))
            move[start:stop] += amp * step * ramp
            move[stop:] += amp * step
        comp = {
            'respiration': nz.respiration_pp * ref * breathing,
            'drift': nz.drift_rms * ref * _drift(n, fs, nz.drift_exponent, rng_ch),
            'white': sd * rng_ch.standard_normal(n),
            'movement': move,
        }
        components[ch] = comp
        measured[ch] = clean[ch] + sum(comp.values())
        if nz.gain is not None:
            gains[ch] = nz.gain * ref
            counts[ch] = _quantise(measured[ch], gains[ch], nz.bits, nz.offset_counts)
    if 'scale' in gains:
        gains['scale_force'] = gains['scale'] * body.k5

    u = (
        _unit(axis, 'axis')
        if axis is not None
        else _unit(streams['axis'].standard_normal(3), 'axis')
    )
    g_vec = (
        np.asarray(gravity, dtype=float)
        if gravity is not None
        else GRAVITY * _orthogonal_unit(u, streams['axis'])
    )
    if g_vec.shape != (3,) or not np.all(np.isfinite(g_vec)):
        raise ParameterError(f'gravity must be a finite 3-vector (m/s^2), got {gravity!r}')
    along = 0.0 if gravity is None else float(g_vec @ u)  # the default is orthogonal
    wrist = measured['wrist'] + along
    nz_w = noises['wrist']
    cross_sd = (
        white_sd['wrist']
        if nz_w.cross_axis_sd is None
        else nz_w.cross_axis_sd * (1.0 if nz_w.absolute else bcg_pp['wrist'])
    )
    cross = cross_sd * streams['axis'].standard_normal((n, 3))
    for start, stop, burst, _ in bursts:
        amp = nz_w.movement_amplitude * (1.0 if nz_w.absolute else bcg_pp['wrist'])
        cross[start:stop] += amp * burst[:, None] * _orthogonal_unit(u, streams['axis'])
    cross -= np.outer(cross @ u, u)
    xyz = np.outer(measured['wrist'], u) + g_vec + cross

    pep = ecg.pep_s if ecg.pep_s is not None else float(streams['ecg'].uniform(*ecg.pep_range_s))
    pep_all = np.clip(
        pep + ecg.pep_sd_s * streams['ecg'].standard_normal(all_onsets.size), 0.02, 0.2
    )
    r_all = all_onsets - pep_all
    ecg_signal = (
        _ecg_waves(t_ext, r_all, ecg.r_amplitude)[record]
        + ecg.baseline_pp * breathing
        + ecg.noise_sd * streams['ecg'].standard_normal(n)
    )
    r_in = r_all[(r_all >= 0) & (r_all * fs < n - 0.5)]

    spans = tuple(
        FlaggedSpan(start, stop, 'movement', 'all', f'burst {(stop - start) / fs:.2f} s')
        for start, stop, _, _ in bursts
    )
    return MeasuredLike(
        fs=float(fs),
        scale_displacement=measured['scale'],
        scale_force=body.k5 * measured['scale'],
        wrist_acceleration=wrist,
        wrist_acceleration_xyz=xyz,
        head_to_foot_axis=u,
        gravity=g_vec,
        ecg=ecg_signal,
        p0=np.array(p0[record]),
        p1=np.array(p1[record]),
        p2=np.array(p2[record]),
        force=np.array(force[record]),
        clean_scale_displacement=clean['scale'],
        clean_wrist_acceleration=clean['wrist'],
        components=components,
        counts=counts,
        gains=gains,
        bcg_pp=bcg_pp,
        noise=noises,
        ecg_spec=ecg,
        body=body,
        subject=fitted,
        variability=variability,
        onsets=onset_times * fs,
        pep=pep_all[inside],
        r_peaks=r_all[inside] * fs,
        ecg_r_peak_indices=np.round(r_in * fs).astype(np.int64),
        scale_waves=truth['scale'],
        wrist_waves=truth['wrist'],
        movement=spans,
    )


def _beat_pp(x: np.ndarray, onsets: np.ndarray) -> float:
    """Median peak-to-peak of the whole beats of x between consecutive onsets (sample
    indices); the whole record's if it has no whole beat."""
    edges = np.ceil(onsets).astype(np.int64)
    pp = [np.ptp(x[a:b]) for a, b in zip(edges, edges[1:]) if b - a > 1]
    return float(np.median(pp)) if pp else float(np.ptp(x))


# CSV ------------------------------------------------------------------------------------

_SCALE_UNITS = {'m': 1.0, 'um': 1e6, 'mm': 1e3}
_WRIST_UNITS = {'m/s^2': 1.0, 'mm/s^2': 1e3, 'g': 1.0 / GRAVITY}
_ECG_UNITS = {'V': 1.0, 'mV': 1e3}


def to_csv_columns(
    rec: MeasuredLike,
    *,
    scale: str | None = 'um',
    wrist: str | None = 'g',
    xyz: bool = False,
    ecg: str | None = 'mV',
    abp: str | None = 'p0',
) -> dict[str, np.ndarray]:
    """The recording as CSV columns: header name (``name [unit]``) -> values, in order.

    Parameters
    ----------
    rec : MeasuredLike
    scale : {'m', 'um', 'mm', 'N', 'counts'} or None
        The scale channel: displacement in m / µm / mm (``scale [um]``), the load cell's
        force (``scale_force [N]``) or raw counts (``scale [counts]``, gain
        ``rec.gains['scale']`` m per count, offset the noise's ``offset_counts``).
    wrist : {'m/s^2', 'mm/s^2', 'g', 'counts'} or None
        The head-to-foot wrist acceleration (``wrist_acc [g]``) or its counts.
    xyz : bool
        Add the three axes ``wrist_acc_x`` / ``_y`` / ``_z`` in the wrist unit (with gravity;
        not with counts).
    ecg : {'V', 'mV'} or None
    abp : {'p0', 'p1', 'p2'} or None
        Which aortic pressure goes in the ``abp [mmHg]`` column.

    Returns
    -------
    dict
        ``'time [s]'`` first, then the channels asked for; arrays of shape (n,) (counts
        int64).

    Raises
    ------
    ParameterError
        For a unit or pressure not listed, or counts of a channel without a gain.
    """
    cols: dict[str, np.ndarray] = {'time [s]': rec.time}
    if scale is not None:
        if scale == 'N':
            cols['scale_force [N]'] = rec.scale_force
        elif scale == 'counts':
            cols['scale [counts]'] = _counts(rec, 'scale')
        else:
            cols[f'scale [{scale}]'] = rec.scale_displacement * _pick(_SCALE_UNITS, scale, 'scale')
    if wrist is not None:
        if wrist == 'counts':
            if xyz:
                raise ParameterError('xyz columns have no counts: give wrist in a unit')
            cols['wrist_acc [counts]'] = _counts(rec, 'wrist')
        else:
            factor = _pick(_WRIST_UNITS, wrist, 'wrist')
            cols[f'wrist_acc [{wrist}]'] = rec.wrist_acceleration * factor
            if xyz:
                for k, name in enumerate('xyz'):
                    cols[f'wrist_acc_{name} [{wrist}]'] = rec.wrist_acceleration_xyz[:, k] * factor
    if ecg is not None:
        cols[f'ecg [{ecg}]'] = rec.ecg * _pick(_ECG_UNITS, ecg, 'ecg')
    if abp is not None:
        if abp not in ('p0', 'p1', 'p2'):
            raise ParameterError(f"abp = {abp!r}: use 'p0', 'p1' or 'p2'")
        cols['abp [mmHg]'] = pa_to_mmhg(getattr(rec, abp))
    return cols


def _pick(units: Mapping[str, float], unit: str, channel: str) -> float:
    if unit not in units:
        raise ParameterError(f'{channel} unit {unit!r}: use one of {", ".join(units)}')
    return units[unit]


def _counts(rec: MeasuredLike, channel: str) -> np.ndarray:
    if channel not in rec.counts:
        raise ParameterError(f'{channel} has no counts: its SensorNoise has no gain')
    return rec.counts[channel]


def write_csv(
    path: str | Path,
    columns: Mapping[str, np.ndarray],
    *,
    comments: Sequence[str] = (),
) -> Path:
    """Write columns (`to_csv_columns`) as a comma-separated file: ``#`` comment lines, then
    the header line, then one row per sample (integers as integers, times to 1 µs, other
    values to 9 significant digits). Returns the path."""
    path = Path(path)
    names = list(columns)
    data = [np.asarray(columns[k]) for k in names]
    fmts = [
        '%d' if np.issubdtype(a.dtype, np.integer) else ('%.6f' if k == 'time [s]' else '%.9g')
        for k, a in zip(names, data)
    ]
    with path.open('w', encoding='utf-8', newline='\n') as f:
        for line in comments:
            f.write(f'# {line}\n')
        f.write(','.join(names) + '\n')
        np.savetxt(f, np.column_stack(data), fmt=fmts, delimiter=',')
    return path
