"""Sample bcg_msgs messages and content equality (other test helpers: helpers.py)."""

from __future__ import annotations

import math

import numpy as np

import bcg_msgs_py as bm


def _signal_waves(
    store,
    signal: str,
    unit: str,
    labels: str,
    polarities: tuple[int, ...],
    rng: np.random.Generator,
    missing: str = '',
):
    Wave, WavePair = store.types[bm.WAVE], store.types[bm.WAVE_PAIR]
    waves = []
    for label, pol in zip(labels, polarities):
        found = label != missing
        waves.append(
            Wave(
                label=label,
                polarity=pol,
                found=found,
                missing_reason='' if found else 'no local extremum in 0.20-0.35 s',
                time_after_onset=float(rng.uniform(0.05, 0.4)) if found else math.nan,
                amplitude=float(rng.normal(0, 1e-6)) if found else math.nan,
            )
        )
    pairs = []
    for a, b in zip(waves, waves[1:]):
        ok = a.found and b.found
        pairs.append(
            WavePair(
                from_label=a.label,
                to_label=b.label,
                valid=ok,
                interval=b.time_after_onset - a.time_after_onset if ok else math.nan,
                amplitude=b.amplitude - a.amplitude if ok else math.nan,
            )
        )
    return store.types[bm.SIGNAL_WAVES](signal=signal, unit=unit, waves=waves, pairs=pairs)


def make_samples(seed: int = 7, n: int = 50) -> dict[str, object]:
    """One filled rosbags message of every bcg_msgs type, from random content."""
    rng = np.random.default_rng(seed)
    store = bm.typestore()
    common = dict(
        stamp_ns=1_700_000_123_456_789,
        sample_rate=1000.0,
        first_sample_index=123_456,
        frame_id='subject-07',
    )
    pressure = bm.make_chunk(
        bm.PRESSURE_CHUNK,
        **common,
        **{k: rng.uniform(8e3, 16e3, n) for k in bm.chunk_signal_names(bm.PRESSURE_CHUNK)},
    )
    force = bm.make_chunk(bm.FORCE_CHUNK, **common, force=rng.normal(0, 0.5, n))
    limb = bm.make_chunk(
        bm.LIMB_BCG_CHUNK,
        **common,
        scale_displacement=rng.normal(0, 1e-6, n),
        wrist_displacement=rng.normal(0, 1e-5, n),
        wrist_acceleration=rng.normal(0, 0.07, n),
    )
    signal = bm.make_chunk(bm.SIGNAL_CHUNK, **common, samples=rng.normal(0, 0.07, n))
    V, P = -1, 1
    scale = _signal_waves(store, 'scale_displacement', 'm', 'IJK', (V, P, V), rng)
    wrist = _signal_waves(store, 'wrist_acceleration', 'm/s^2', 'JKL', (P, V, P), rng, missing='L')
    forcew = _signal_waves(store, 'force', 'N', 'IJK', (V, P, V), rng)
    beat = store.types[bm.BEAT_FEATURES](
        header=bm.make_header(1_700_000_124_000_000, 'subject-07'),
        beat_index=42,
        onset_sample_index=124_000,
        onset_time=124.0,
        duration=0.83,
        valid=True,
        invalid_reason='',
        scale=scale,
        wrist=wrist,
        force=forcew,
    )
    value = store.types[bm.BP_VALUE]
    estimates = {
        name: value(value=v, sd=v * 0.1, valid=True, reason='', calibrated=cal)
        for name, v, cal in (
            ('pwv', float(rng.uniform(5, 12)), False),
            ('ptt', float(rng.uniform(0.05, 0.1)), False),
            ('pp', float(rng.uniform(4e3, 6e3)), True),
            ('ppa', float(rng.uniform(1.0, 1.5)), False),
        )
    }
    for name in ('dbp', 'mbp', 'sbp'):
        estimates[name] = value(
            value=math.nan,
            sd=math.nan,
            valid=False,
            reason='not in the waves: needs a cuff reading',
            calibrated=False,
        )
    bp = store.types[bm.BP_ESTIMATE](
        header=bm.make_header(1_700_000_124_000_000, 'subject-07'),
        beat_index=42,
        onset_sample_index=124_000,
        onset_time=124.0,
        estimator='ridge',
        sensor='wrist',
        n_beats=1,
        heart_rate_bpm=72.3,
        valid=True,
        invalid_reason='',
        **estimates,
    )
    return {
        bm.PRESSURE_CHUNK: pressure,
        bm.FORCE_CHUNK: force,
        bm.LIMB_BCG_CHUNK: limb,
        bm.SIGNAL_CHUNK: signal,
        bm.WAVE: scale.waves[0],
        bm.WAVE_PAIR: scale.pairs[0],
        bm.SIGNAL_WAVES: wrist,
        bm.BEAT_FEATURES: beat,
        bm.BP_VALUE: estimates['dbp'],
        bm.BP_ESTIMATE: bp,
    }


def cdr(msg) -> bytes:
    """The CDR bytes of a rosbags message: equal bytes <=> equal content (NaN included)."""
    return bytes(bm.typestore().serialize_cdr(msg, msg.__msgtype__))


_SIZES = {
    'float64': 8,
    'uint64': 8,
    'int64': 8,
    'float32': 4,
    'uint32': 4,
    'int32': 4,
    'uint16': 2,
    'int16': 2,
    'uint8': 1,
    'int8': 1,
    'bool': 1,
    'byte': 1,
    'char': 1,
}


def cdr_padding(msg) -> set[int]:
    """Byte positions of CDR alignment padding in the serialization of a rosbags message.

    Walks the type's field definitions with the XCDR1 rules: a primitive is aligned to its
    size, counted from the end of the 4-byte encapsulation header; strings and sequences
    start with a 4-byte count. Only the features bcg_msgs and std_msgs/Header use.
    """
    from rosbags.interfaces import Nodetype

    fielddefs = bm.typestore().fielddefs
    pads: set[int] = set()
    pos = 4

    def align(size: int) -> None:
        nonlocal pos
        while (pos - 4) % size:
            pads.add(pos)
            pos += 1

    def base(name: str, value) -> None:
        nonlocal pos
        if name == 'string':
            align(4)
            pos += 4 + len(value.encode()) + 1
        else:
            align(_SIZES[name])
            pos += _SIZES[name]

    def walk(value, msgtype: str) -> None:
        nonlocal pos
        for field, (kind, spec) in fielddefs[msgtype][1]:
            item = getattr(value, field)
            if kind == Nodetype.BASE:
                base(spec[0], item)
            elif kind == Nodetype.NAME:
                walk(item, spec)
            else:
                (ekind, espec), _ = spec
                align(4)
                pos += 4
                for element in item:
                    if ekind == Nodetype.NAME:
                        walk(element, espec)
                    else:
                        base(espec[0], element)

    walk(msg, msg.__msgtype__)
    assert pos == len(cdr(msg)), 'padding walker out of step with the serializer'
    return pads


def plain(value):
    """A decoded mcap-ros2 object as plain Python, for comparison with as_mapping()."""
    if hasattr(value, '__slots__'):
        return {k: plain(getattr(value, k)) for k in value.__slots__}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def same(a, b) -> bool:
    """Deep equality of plain data where NaN equals NaN."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def numbers(mapping, prefix=''):
    """Flatten a message mapping to {path: value} for numeric comparison."""
    out = {}
    for k, v in mapping.items():
        if isinstance(v, dict):
            out.update(numbers(v, f'{prefix}{k}.'))
        elif isinstance(v, list):
            for i, x in enumerate(v):
                out.update(
                    numbers(x, f'{prefix}{k}[{i}].')
                    if isinstance(x, dict)
                    else {f'{prefix}{k}[{i}]': x}
                )
        else:
            out[prefix + k] = v
    return out


def assert_same_beat(msg, record, *, tol=1e-9, skip=()):
    """A received BeatFeatures equals a core BeatRecord (floats to ``tol`` relative)."""
    got = numbers(bm.as_mapping(msg))
    want = numbers(bm.as_mapping(bm.to_message(bm.BEAT_FEATURES, record)))
    for key in ('header.stamp.sec', 'header.stamp.nanosec', 'header.frame_id', *skip):
        got.pop(key), want.pop(key)
    assert got.keys() == want.keys()
    for key, w in want.items():
        g = got[key]
        if isinstance(w, float):
            assert (math.isnan(g) and math.isnan(w)) or abs(g - w) <= tol * max(1, abs(w)), (
                msg.onset_sample_index,
                key,
                g,
                w,
            )
        else:
            assert g == w, (msg.onset_sample_index, key, g, w)
