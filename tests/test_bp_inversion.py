"""Model-based BP features (bp_inversion): recovery, marginalisation, validity, identifiability."""

from __future__ import annotations

import dataclasses
import functools
import math

import pytest

from bcg_nodes.core import bp_inversion as bi
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.units import mmhg_to_pa, pa_to_mmhg

HR = 70.0
# Truths off every grid node: (PWV m/s, PP mmHg)
TRUTHS = ((7.8, 40.0), (6.2, 42.0))


@functools.cache
def library() -> bi.BeatLibrary:
    """A small grid: 4 PWV x 2 PP x 1 HR (8 fit_subject calls, ~10 s)."""
    return bi.BeatLibrary.build(
        pwv=(5.5, 7.0, 8.5, 10.0), pp=(mmhg_to_pa(35.0), mmhg_to_pa(45.0)), heart_rate_bpm=(HR,)
    )


@functools.cache
def observed(pwv: float, pp_mmhg: float, hr: float = HR) -> dict:
    """The typical beat's waves at the truth (its own fit_subject, Table 1 body)."""
    return bi.typical_waves(pwv, mmhg_to_pa(pp_mmhg), hr)


@pytest.mark.unit
@pytest.mark.slow
def test_known_body_recovers_pwv_and_pp() -> None:
    lib = library()
    for pwv, pp in TRUTHS:
        r = bi.invert(observed(pwv, pp), lib, heart_rate_bpm=HR, body=BodyParams())
        assert r.valid, r.reason
        assert r.body_mode == 'given'
        assert abs(r.estimate['pwv'] / pwv - 1.0) < 0.04, r.estimate
        assert abs(r.estimate['pp'] / mmhg_to_pa(pp) - 1.0) < 0.05, r.estimate
        assert math.isclose(r.estimate['ptt'], lib.outlet_distance / r.estimate['pwv'])
        assert 0 < r.sd['pwv'] < 1.0 and 0 < r.sd['pp'] < mmhg_to_pa(10.0)
        assert r.residual < 5.0


@pytest.mark.unit
def test_marginalised_body_widens_and_covers_the_truth() -> None:
    lib = library()
    for pwv, pp in TRUTHS:
        obs = observed(pwv, pp)
        known = bi.invert(obs, lib, heart_rate_bpm=HR)
        marg = bi.invert(obs, lib, heart_rate_bpm=HR, body_prior='marginalise', n_draws=12)
        assert marg.body_mode == 'marginalise' and marg.valid, marg.reason
        assert marg.sd['pwv'] > known.sd['pwv'] and marg.sd['pp'] > known.sd['pp']
        lo, hi = marg.interval['pwv']
        assert lo < pwv < hi
        lo, hi = marg.interval['pp']
        assert lo < mmhg_to_pa(pp) < hi


@pytest.mark.unit
def test_out_of_grid_is_flagged_invalid() -> None:
    lib = library()
    fast = bi.invert(observed(12.0, 35.0), lib, heart_rate_bpm=HR)
    assert not fast.valid and 'grid edge' in fast.reason, fast
    wrong_hr = bi.invert(observed(7.8, 40.0), lib, heart_rate_bpm=90.0)
    assert not wrong_hr.valid and 'heart rate' in wrong_hr.reason
    assert math.isnan(wrong_hr.estimate['pwv'])


@pytest.mark.unit
def test_bad_input_errors() -> None:
    lib = library()
    obs = observed(7.8, 40.0)
    with pytest.raises(InputError):
        bi.invert(obs, lib)  # a mapping needs the heart rate
    with pytest.raises(InputError):
        bi.invert([], lib, heart_rate_bpm=HR)
    with pytest.raises(InputError):
        bi.invert({'scale': obs['scale']}, lib, heart_rate_bpm=HR)  # no wrist waves
    with pytest.raises(ParameterError):
        bi.invert(obs, lib, heart_rate_bpm=HR, signals=('ecg',))
    with pytest.raises(ParameterError):
        bi.invert(obs, lib, heart_rate_bpm=HR, body_prior='flat')
    with pytest.raises(ParameterError):
        bi.BeatLibrary.build(pwv=(8.0,))
    with pytest.raises(ParameterError):
        bi.draw_bodies(0)


@pytest.mark.unit
def test_wrong_body_biases_and_draws_stay_in_prior() -> None:
    lib = library()
    bodies = bi.draw_bodies(5, spread=0.2, rng=1)
    nominal = BodyParams()
    for b in bodies:
        for f in dataclasses.fields(b):
            assert 0.8 <= getattr(b, f.name) / getattr(nominal, f.name) <= 1.2
    # the own body recovers PWV at least about as well as Table 1 does
    obs = bi.typical_waves(7.8, mmhg_to_pa(40.0), HR, bodies[0])
    own = bi.invert(obs, lib, heart_rate_bpm=HR, body=bodies[0])
    table1 = bi.invert(obs, lib, heart_rate_bpm=HR)
    assert abs(own.estimate['pwv'] - 7.8) < abs(table1.estimate['pwv'] - 7.8) + 0.2


@pytest.mark.unit
def test_identifiability_numbers() -> None:
    truths = [(7.0, mmhg_to_pa(40.0)), (8.0, mmhg_to_pa(35.0)), (6.5, mmhg_to_pa(42.0))]
    out = bi.identifiability(library(), truths, heart_rate_bpm=HR, n_draws=8)
    assert set(out) == {'scale', 'wrist', 'both'}
    for sensor, feats in out.items():
        for name in ('pwv', 'pp'):
            n = feats[name]
            assert all(math.isfinite(v) for v in n.values()), (sensor, name, n)
            # the body prior spreads the estimates beyond the noise; calibration narrows it
            assert n['population_sd'] > n['calibrated_sd'] * 0.8, (sensor, name, n)
    with pytest.raises(ParameterError):
        bi.identifiability(library(), truths[:1], heart_rate_bpm=HR)


@pytest.mark.unit
def test_pp_beyond_the_axis_is_flagged_with_value_and_range() -> None:
    lib = library()  # PP axis 35-45 mmHg
    for pp in (55.0, 28.0):
        r = bi.invert(observed(7.8, pp), lib, heart_rate_bpm=HR)
        assert not r.valid, r
        got = pa_to_mmhg(r.estimate['pp'])
        assert (got > 45.0) if pp > 45.0 else (got < 35.0), r.estimate
        assert f'PP {got:.1f} mmHg' in r.reason and '(35-45 mmHg)' in r.reason, r.reason
    inside = bi.invert(observed(7.8, 40.0), lib, heart_rate_bpm=HR)
    assert inside.valid, inside.reason
    assert lib.covers_pp(mmhg_to_pa(40.0)) and not lib.covers_pp(mmhg_to_pa(45.5))


@pytest.mark.unit
def test_heart_rate_beyond_the_axis_names_value_and_range() -> None:
    r = bi.invert(observed(7.8, 40.0), library(), heart_rate_bpm=90.0)
    assert not r.valid and '90.0 bpm' in r.reason and '(70 ± 2.5 bpm)' in r.reason, r.reason


@functools.cache
def holed_library() -> bi.BeatLibrary:
    """PWV 5-8 m/s x PP 40/50 mmHg at 70 bpm: a 5 m/s tree cannot reach 50 mmHg (~3 s)."""
    return bi.BeatLibrary.build(
        pwv=(5.0, 6.5, 8.0), pp=(mmhg_to_pa(40.0), mmhg_to_pa(50.0)), heart_rate_bpm=(HR,)
    )


@pytest.mark.unit
def test_unreachable_node_is_left_unbuilt_gain_filled_and_flagged() -> None:
    lib = holed_library()
    with pytest.raises(ParameterError, match='cannot reach 120/70 mmHg'):
        bi._beat(5.0, mmhg_to_pa(50.0), HR, mmhg_to_pa(70.0), 1000.0)
    assert lib.built.tolist() == [[[True], [False]], [[True], [True]], [[True], [True]]]
    nodes = lib.node_features(BodyParams(), ('wrist',))
    is_log = bi._is_log(('wrist',))
    filled, below = nodes[0, 1, 0], nodes[0, 0, 0]
    assert (filled[~is_log] == below[~is_log]).all()  # times of the nearest built PP node
    assert filled[is_log] == pytest.approx(below[is_log] + math.log(50.0 / 40.0))
    # in a cell touching the unbuilt node: flagged, naming it; elsewhere valid
    near = bi.invert(observed(6.0, 45.0), lib, heart_rate_bpm=HR, signals=('wrist',))
    assert not near.valid and 'cannot reach (5 m/s, 50 mmHg, 70 bpm' in near.reason, near
    far = bi.invert(observed(7.5, 45.0), lib, heart_rate_bpm=HR, signals=('wrist',))
    assert far.valid, far.reason
    assert abs(far.estimate['pwv'] - 7.5) < 0.3, far.estimate
    with pytest.raises(ParameterError, match='reaches none of PP 55-60 mmHg at 5 m/s'):
        bi.BeatLibrary.build(
            pwv=(5.0, 6.5), pp=(mmhg_to_pa(55.0), mmhg_to_pa(60.0)), heart_rate_bpm=(HR,)
        )


@pytest.mark.unit
@pytest.mark.slow
def test_default_library_reads_the_representative_subject() -> None:
    """bags/representative's subject (9.5 m/s, 118/64 mmHg, 72 bpm; its BP generator's own
    tree, Table 1 body): the default library (PP to 60 mmHg) reads its PWV; a library whose
    PP axis stops at 40 mmHg flags it instead of reading ~11.6 m/s."""
    from bcg_nodes.samples import REPRESENTATIVE_SUBJECT as subject

    pp, dbp = subject.sbp - subject.dbp, subject.dbp
    obs = bi.typical_waves(9.5, pp, subject.heart_rate_bpm, dbp=dbp)
    lib = bi.BeatLibrary.build()
    assert not lib.built.all() and lib.built.sum() > 0.9 * lib.built.size
    for signals in (('wrist',), ('scale',)):
        r = bi.invert(obs, lib, heart_rate_bpm=subject.heart_rate_bpm, signals=signals)
        assert r.valid, (signals, r.reason)
        assert abs(r.estimate['pwv'] - 9.5) < 0.3, (signals, r.estimate)
        assert abs(r.estimate['pp'] / pp - 1.0) < 0.1, (signals, r.estimate)
    cut = bi.BeatLibrary.build(
        pwv=(8.0, 9.5, 11.0, 12.5), pp=bi.DEFAULT_PP[:4], heart_rate_bpm=(subject.heart_rate_bpm,)
    )
    r = bi.invert(obs, cut, heart_rate_bpm=subject.heart_rate_bpm, signals=('wrist',))
    assert not r.valid and "beyond the library's PP axis (25-40 mmHg)" in r.reason, r.reason


@pytest.mark.unit
@pytest.mark.xfail(
    strict=True,
    reason='at 11 m/s above ~45 mmHg the scale amplitudes stop scaling with PP (fit_subject: '
    'compliance at its bound, the stroke volume grows) and its features are not monotone '
    'between PP nodes: the scale reads (11.0 m/s, 57.5 mmHg) as ~12.4 m/s, 55 mmHg, valid',
)
def test_scale_reads_a_stiff_high_pp_subject() -> None:
    lib = bi.BeatLibrary.build(
        pwv=(8.0, 9.5, 11.0, 12.5),
        pp=tuple(mmhg_to_pa(v) for v in (50.0, 55.0, 60.0)),
        heart_rate_bpm=(HR,),
    )
    r = bi.invert(observed(11.0, 57.5), lib, heart_rate_bpm=HR, signals=('scale',))
    assert not r.valid or abs(r.estimate['pwv'] - 11.0) < 0.3, (r.estimate, r.reason)
