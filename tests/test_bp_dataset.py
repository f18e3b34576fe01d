"""Simulated BP datasets: reproducible for any worker count, split by subject, targets that
are the tree's and the beats' own, interventions that move them within a person, a lossless
save / load, and specs that refuse bad values."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bcg_nodes.core.arteries import ArterialTree
from bcg_nodes.core.bp_dataset import (
    FEATURES,
    TARGETS,
    BpDataset,
    DatasetSpec,
    Interventions,
    SubjectDraw,
    benchmark_dataset,
    simulate_dataset,
)
from bcg_nodes.core.cohort import Spread
from bcg_nodes.core.errors import InputError, ParameterError
from bcg_nodes.core.measured_like import MODERATE, SensorNoise
from bcg_nodes.core.units import pa_to_mmhg

pytestmark = pytest.mark.unit

SPEC = DatasetSpec(fs=250.0, segment_s=8.0, interventions=Interventions(n_segments=2))


@pytest.fixture(scope='module')
def dataset() -> BpDataset:
    return simulate_dataset(SPEC, 3, rng=17, workers=2)


def _same(a: BpDataset, b: BpDataset) -> None:
    assert a.n_beats == b.n_beats
    np.testing.assert_array_equal(a.features, b.features)
    for k in TARGETS:
        np.testing.assert_array_equal(a.targets[k], b.targets[k])
    for name in ('subject_id', 'segment_id', 'onset_s', 'valid', 'reason'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.draws == b.draws


def test_same_seed_same_dataset_for_any_worker_count(dataset: BpDataset) -> None:
    # subject i has the i-th child seed whatever n and workers: subject 0 alone in this
    # process is subject 0 of the 3 simulated by 2 workers
    seen: list[tuple[int, int]] = []
    serial = simulate_dataset(
        SPEC, 1, rng=17, workers=1, progress=lambda done, total: seen.append((done, total))
    )
    assert seen == [(1, 1)]
    _same(serial, dataset.subset([0]))
    assert [d.subject_id for d in dataset.draws] == [0, 1, 2]
    assert np.all(np.diff(dataset.subject_id) >= 0)
    assert dataset.features.shape == (dataset.n_beats, len(FEATURES))
    assert set(dataset.targets) == set(TARGETS)
    assert dataset.valid.mean() > 0.9
    assert dataset.usable().sum() > 0.7 * dataset.n_beats
    assert len({d.segments[0] for d in dataset.draws}) == 3  # independent subjects


def test_split_keeps_subjects_apart(dataset: BpDataset) -> None:
    train, test = dataset.split(0.3, rng=3)
    assert len(test.subjects) == 1 and len(train.subjects) == 2
    assert not set(train.subject_id) & set(test.subject_id)
    assert set(train.subjects) | set(test.subjects) == set(dataset.subjects)
    assert train.n_beats + test.n_beats == dataset.n_beats
    assert [d.subject_id for d in test.draws] == list(test.subjects)
    again = dataset.split(0.3, rng=3)[1]
    np.testing.assert_array_equal(again.subjects, test.subjects)
    with pytest.raises(ParameterError):
        dataset.split(1.0)
    with pytest.raises(ParameterError):
        dataset.subset([2]).split(0.5)


def test_targets_are_the_tree_and_the_beats(dataset: BpDataset) -> None:
    for draw in dataset.draws:
        for seg, subj in enumerate(draw.segments):
            m = (
                (dataset.subject_id == draw.subject_id)
                & (dataset.segment_id == seg)
                & dataset.valid
            )
            assert m.sum() >= 5
            tree = ArterialTree(subj.arteries)
            pwv = dataset.targets['aortic_pwv_m_s'][m]
            np.testing.assert_allclose(pwv, subj.arteries.aortic_pwv, rtol=1e-9)  # drawn
            np.testing.assert_allclose(pwv, tree.aortic_pwv, rtol=1e-9)
            np.testing.assert_allclose(
                dataset.targets['ptt_outlet_s'][m],
                tree.site_distance('iliac_bifurcation') / pwv,
                rtol=1e-9,
            )
            assert np.all(dataset.targets['ptt_arch_s'][m] < dataset.targets['ptt_outlet_s'][m])
            sbp, dbp, pp, mbp = (
                dataset.targets[k][m] for k in ('sbp_pa', 'dbp_pa', 'pp_pa', 'mbp_pa')
            )
            np.testing.assert_allclose(pp, sbp - dbp)
            assert np.all((dbp < mbp) & (mbp < sbp))
            # the beats' pressures scatter (Variability.typical) about the fitted targets
            assert abs(pa_to_mmhg(np.mean(sbp) - subj.sbp)) < 4.0
            assert abs(pa_to_mmhg(np.mean(dbp) - subj.dbp)) < 4.0
            assert np.std(sbp) > 0
            hr = dataset.targets['heart_rate_bpm'][m]
            assert abs(np.mean(hr) - subj.heart_rate_bpm) < 6.0
            rr = dataset.column('rr_s')[m]
            np.testing.assert_allclose(60.0 / hr, rr, atol=0.02)  # detected vs exact beat
            ppa = dataset.targets['ppa'][m]
            assert np.all((ppa > 1.0) & (ppa < 2.0))


def test_interventions_change_the_targets_within_a_person(dataset: BpDataset) -> None:
    drawn_pp, beat_pp = [], []
    for draw in dataset.draws:
        base, later = draw.segments
        assert later.arteries.aortic_pwv != base.arteries.aortic_pwv
        assert later.heart_rate_bpm == base.heart_rate_bpm
        assert later.arteries.length_scale == base.arteries.length_scale
        mine = dataset.subject_id == draw.subject_id
        pwv = [
            np.unique(dataset.targets['aortic_pwv_m_s'][mine & (dataset.segment_id == s)])
            for s in (0, 1)
        ]
        assert all(p.size == 1 for p in pwv) and pwv[0] != pwv[1]
        for s, subj in enumerate(draw.segments):
            m = mine & (dataset.segment_id == s) & dataset.valid
            drawn_pp.append(subj.sbp - subj.dbp)
            beat_pp.append(np.mean(dataset.targets['pp_pa'][m]))
    assert np.corrcoef(drawn_pp, beat_pp)[0, 1] > 0.95
    assert np.ptp(beat_pp) > 0


def test_save_load_round_trip(dataset: BpDataset, tmp_path) -> None:
    path = tmp_path / 'bp.npz'
    path.write_bytes(b'old')
    assert dataset.save(path) == path
    assert sorted(p.name for p in tmp_path.iterdir()) == ['bp.npz']  # no temporary left
    back = BpDataset.load(path)
    _same(dataset, back)
    assert back.spec == dataset.spec
    assert back.feature_names == FEATURES
    (tmp_path / 'junk.npz').write_bytes(b'not a zip')
    with pytest.raises(InputError):
        BpDataset.load(tmp_path / 'junk.npz')
    with pytest.raises(InputError):
        BpDataset.load(tmp_path / 'missing.npz')


def test_bad_specs_raise() -> None:
    for bad in (
        dict(fs=50.0),
        dict(segment_s=1.0),
        dict(body_sd=-0.1),
        dict(body_tail_df=2.0),
        dict(noise='loud'),
        dict(noise={'scale': MODERATE}),
        dict(noise={'scale': MODERATE, 'wrist': dataclasses.replace(MODERATE, amplitude_sd=0)}),
        dict(cohort=None),
    ):
        with pytest.raises(ParameterError):
            DatasetSpec(**bad)
    for bad_iv in (dict(n_segments=0), dict(n_segments=2.0), dict(pwv_ratio=Spread(0, 0, 0, 0))):
        with pytest.raises(ParameterError):
            Interventions(**bad_iv)
    assert DatasetSpec(noise=20.0).noise == SensorNoise(snr_db=20.0)
    for n, workers in ((0, 1), (2, 0), (True, 1)):
        with pytest.raises(ParameterError):
            simulate_dataset(SPEC, n, rng=0, workers=workers)


def test_draws_are_one_person_each(dataset: BpDataset) -> None:
    draw = dataset.draws[0]
    assert SubjectDraw.from_dict(draw.as_dict()) == draw
    other = dataset.draws[1].segments[1]
    with pytest.raises(ParameterError):
        SubjectDraw(0, draw.body, (draw.segments[0], other))
    with pytest.raises(ParameterError):
        SubjectDraw(0, draw.body, ())
    # 17 body parameters, drawn log-normally about Table 1 (20 % SD): all differ
    ratios = np.array([getattr(draw.body, k) / getattr(SPEC.body, k) for k in draw.body.names()])
    assert ratios.size == 17 and np.all(ratios != 1.0)
    assert np.all((ratios > np.exp(-0.8 - 1e-12)) & (ratios < np.exp(0.8 + 1e-12)))


def test_benchmark_reports_speed() -> None:
    spec = dataclasses.replace(SPEC, interventions=Interventions(n_segments=1), segment_s=5.0)
    b = benchmark_dataset(1, workers=1, spec=spec)
    assert b['subjects'] == 1 and b['workers'] == 1 and b['beats'] > 0
    assert b['subjects_per_s'] == pytest.approx(1 / b['seconds'])


def test_a_beat_under_the_pulse_floor_redraws_the_recording() -> None:
    """A segment whose variability draws one beat's pulse pressure under the schedule's
    10 mmHg floor is redrawn from its seed's next child instead of ending the dataset (at the
    defaults about one subject in 150 did: a 200-subject run ended at subject 160)."""
    from bcg_nodes.core.body import BodyParams
    from bcg_nodes.core.bp_dataset import BP_POPULATION, _recording
    from bcg_nodes.core.cohort import generate_cohort
    from bcg_nodes.core.measured_like import make_measured_like
    from bcg_nodes.core.schedule import Variability
    from bcg_nodes.core.units import mmhg_to_pa

    def mmhg(v: float) -> Spread:
        return Spread(mmhg_to_pa(v), mmhg_to_pa(0.5), mmhg_to_pa(v - 1), mmhg_to_pa(v + 1))

    cohort = dataclasses.replace(BP_POPULATION, sbp=mmhg(92.0), dbp=mmhg(70.0))  # PP ~22 mmHg
    wide = dataclasses.replace(Variability.typical(), sbp_sd=mmhg_to_pa(8.0))
    spec = dataclasses.replace(SPEC, cohort=cohort, variability=wide)
    fitted = generate_cohort(1, cohort, rng=3)[0]
    body = BodyParams()

    def direct(seed: np.random.SeedSequence):
        return make_measured_like(
            spec.segment_s,
            spec.fs,
            subject=fitted,
            body=body,
            noise=spec.noise,
            variability=wide,
            rng=np.random.default_rng(seed),
        )

    failing = None
    for k in range(30):  # a seed whose first draw has a beat under the floor
        try:
            direct(np.random.SeedSequence(k))
        except ParameterError as exc:
            assert 'pulse pressure' in str(exc)
            failing = k
            break
    assert failing is not None, 'no seed drew a beat under the floor: the test proves nothing'
    rec = _recording(fitted, body, spec, np.random.SeedSequence(failing))
    again = _recording(fitted, body, spec, np.random.SeedSequence(failing))
    np.testing.assert_array_equal(rec.p0, again.p0)  # the redraw is seeded too
    assert rec.p0.size == pytest.approx(spec.segment_s * spec.fs, abs=2)


def test_a_cohort_grows_in_parts_equal_to_one_run(dataset: BpDataset) -> None:
    # subjects 1-2 of the seed on their own, joined to subject 0: the 3-subject run
    rest = simulate_dataset(SPEC, 2, rng=17, workers=1, first_subject=1)
    assert [d.subject_id for d in rest.draws] == [1, 2]
    _same(BpDataset.concat([rest, dataset.subset([0])]), dataset)
    with pytest.raises(InputError, match='share subject ids'):
        BpDataset.concat([dataset, rest])
    a = dataclasses.replace(dataset.subset([0]), spec={**dataset.spec, 'run': {'seed': 17}})
    b = dataclasses.replace(rest, spec={**rest.spec, 'run': {'first_subject': 1}})
    joined = BpDataset.concat([a, b])
    assert joined.spec['run'] == {'parts': [{'seed': 17}, {'first_subject': 1}]}
    assert {k: v for k, v in joined.spec.items() if k != 'run'} == dataset.spec
    assert joined.spec['cohort'] == dataset.spec['cohort']  # the population, kept
    with pytest.raises(InputError, match='another spec'):
        other = simulate_dataset(
            DatasetSpec(fs=250.0, segment_s=8.0, interventions=Interventions(n_segments=1)),
            1,
            rng=17,
            workers=1,
            first_subject=5,
        )
        BpDataset.concat([dataset, other])
    with pytest.raises(ParameterError, match='first_subject'):
        simulate_dataset(SPEC, 1, rng=17, first_subject=-1)
