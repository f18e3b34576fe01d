"""bp_estimator: per-beat features (BeatFeatures) -> per-beat BP features (BpEstimate).

Subscribes ``input_topic`` (``/bcg/beats``, the model's beats; ``/measured/beats`` for a
measured BCG), publishes ``output_topic`` (``/bcg/bp_estimate``): one ``BpEstimate`` per
beat received, in order, stamped as the beat (its header's stamp and frame). A thin
adapter: each beat is turned into a core ``BeatRecord`` (:func:`bcg_msgs_py.beat_record`)
and handed to one :class:`~bcg_nodes.core.bp_estimator.BpEstimator`, the core's, which
``bcg estimate BAG`` runs offline: the node's estimates equal
:func:`~bcg_nodes.core.bp_estimator.estimate_beats` on the same beats.

``estimator`` (``ridge``: the data-driven regression, ``model``: the model-based inversion,
whose beat library is built when the node starts: tens of seconds, once per process),
``sensor`` (``scale``, ``wrist`` or ``both``), ``model_file`` (ridge: a trained model, ``''``
the shipped one), ``body`` (model: the person's body parameters as ``NAME=VALUE``, e.g. what
``bcg fit`` gives; empty: Table 1), ``body_prior`` and ``ensemble_beats`` (model) are
read-only: they make the estimator. An invalid beat gives an invalid estimate with the
reason, never a value.

Calibration readings (a cuff's SBP / DBP, a tonometer's PWV or PTT) are the ``readings``
parameter: one text per reading as :func:`~bcg_nodes.core.bp_estimator.parse_reading`
reads it (``t=30,sbp=120,dbp=80,unit=mmHg``; ``t`` on the beats' onset clock, s). A reading
taken later is *added* to it at run time (``bcg param set /bp_estimator readings
"[...old, new]"``, ``ros2 param set``): a parameter rather than a topic, because the set
call answers: a malformed reading, or a list that drops or changes a reading already given
(a calibration applied cannot be taken back), is refused with the reason and the old list
kept, and the readings in force stay readable (``param get``, a parameter dump) for what was
recorded. A reading is applied once the beats have passed its window, as offline.

A beat earlier than the last one (a new stream: the analysis restarted, ``--loop``) starts
the estimator over, with the readings of the parameter; diagnostics count ``beats``,
``estimates``, ``valid_estimates``, ``readings``, ``reading_errors``, ``restarts`` and
``beats_refused`` (a beat the core cannot take, e.g. with a NaN onset: logged, dropped) and
show the calibration in force.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping, Sequence
from typing import Any

import bcg_msgs_py as bm
from bcg_nodes.core import bp_estimator as core
from bcg_nodes.core.body import BodyParams
from bcg_nodes.core.bp_inversion import BODY_PRIORS
from bcg_nodes.core.checks import assignments
from bcg_nodes.core.errors import LimbBcgError, ParameterError
from bcg_nodes.nodes.common import BcgNode, Param, one_of
from bcg_nodes.topics import BEATS, BP_ESTIMATE, MEASURED_BEATS, MEASURED_BP_ESTIMATE

__all__ = ['BpEstimatorNode', 'MeasuredBpEstimatorNode', 'main', 'measured_main']


def _readings_check(value: Any) -> str | None:
    for i, text in enumerate(value):
        try:
            core.parse_reading(text)
        except ParameterError as exc:
            return f'item {i}: {exc}'
    return None


def _body(value: Any) -> BodyParams | None:
    return BodyParams.from_mapping(assignments(value, 'item')) if value else None


def _body_check(value: Any) -> str | None:
    try:
        _body(value)
    except LimbBcgError as exc:
        return str(exc)
    return None


def _ensemble_check(value: Any) -> str | None:
    return None if 1 <= value <= 100 else f'must be within 1-100, got {value}'


class BpEstimatorNode(BcgNode):
    """Per-beat BP features (PWV, PTT, PP, PPA; DBP, MBP, SBP once calibrated) from the beats.

    Thin adapter: BeatFeatures -> :class:`BpEstimator` -> BpEstimate.
    """

    NAME = 'bp_estimator'
    INPUT, OUTPUT = BEATS, BP_ESTIMATE

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(
            self.NAME,
            [
                Param(
                    'estimator',
                    'ridge',
                    'ridge (data-driven regression) or model (model-based inversion)',
                    one_of(*core.ESTIMATORS),
                    read_only=True,
                ),
                Param(
                    'sensor',
                    'wrist',
                    'the BCG read: scale, wrist or both',
                    one_of(*core.SENSORS),
                    read_only=True,
                ),
                Param(
                    'model_file',
                    '',
                    "ridge: the trained model (JSON of bcg estimate train); '' the shipped one",
                    read_only=True,
                ),
                Param(
                    'body_prior',
                    'table1',
                    'model: the body taken as Table 1 (table1) or unknown and marginalised '
                    '(marginalise)',
                    one_of(*BODY_PRIORS),
                    read_only=True,
                ),
                Param(
                    'body',
                    [],
                    "model: the person's body parameters, NAME=VALUE in SI units (e.g. "
                    "'k5=900e3', what bcg fit gives); empty: Table 1",
                    _body_check,
                    read_only=True,
                ),
                Param(
                    'ensemble_beats',
                    10,
                    'model: the last valid beats inverted together (1-100)',
                    _ensemble_check,
                    read_only=True,
                ),
                Param(
                    'readings',
                    [],
                    "calibration readings, e.g. 't=30,sbp=120,dbp=80,unit=mmHg' or "
                    "'t=30,pwv=7.5' (t: s on the beats' onset clock); add later ones at run time",
                    _readings_check,
                ),
                Param('input_topic', self.INPUT, 'BeatFeatures topic', read_only=True),
                Param('output_topic', self.OUTPUT, 'BpEstimate topic', read_only=True),
            ],
            **kwargs,
        )
        from bcg_msgs.msg import BeatFeatures, BpEstimate

        self._given: list[str] = list(self.param('readings'))
        self._estimator = self._make()
        if self.param('estimator') == 'model':  # built now, not in the first beat's callback
            self.get_logger().info('building the beat library of the model-based estimator')
            _ = self._estimator.library
        self._errors_seen = 0
        self._last_onset = -math.inf  # s, the last beat's onset
        self.add_on_set_parameters_callback(self._readings_only_added)
        qos = self.qos()
        self._pub = self.create_publisher(BpEstimate, self.param('output_topic'), qos)
        self.create_subscription(
            BeatFeatures, self.param('input_topic'), self._on_beat, qos, raw=True
        )

    @property
    def estimator(self) -> core.BpEstimator:
        """The core estimator in use (its ``calibration``, ``reading_errors``)."""
        return self._estimator

    def _make(self) -> core.BpEstimator:
        """A new core estimator from the parameters, with the readings given so far."""
        bundle = None
        if self.param('estimator') == 'ridge' and self.param('model_file'):
            try:
                bundles = core.load_bundles(self.param('model_file'))
            except OSError as exc:
                raise ParameterError(
                    f'{self.NAME}: parameter model_file {self.param("model_file")}: '
                    f'{exc.strerror or exc}'
                ) from None
            except LimbBcgError as exc:
                raise ParameterError(f'{self.NAME}: parameter model_file: {exc}') from None
            bundle = bundles.get(self.param('sensor'))
            if bundle is None:
                raise ParameterError(
                    f'{self.NAME}: parameter model_file {self.param("model_file")} has no '
                    f'{self.param("sensor")} model (it has {", ".join(sorted(bundles))})'
                )
        try:
            return core.BpEstimator(
                self.param('estimator'),
                self.param('sensor'),
                bundle=bundle,
                body=_body(self.param('body')),
                body_prior=self.param('body_prior'),
                ensemble_beats=self.param('ensemble_beats'),
                readings=[core.parse_reading(t) for t in self._given],
            )
        except LimbBcgError as exc:
            raise ParameterError(f'{self.NAME}: {exc}') from None

    # -- readings -------------------------------------------------------------------------

    def _readings_only_added(self, params: list[Any]) -> Any:
        from rcl_interfaces.msg import SetParametersResult

        for p in params:
            if p.name != 'readings':
                continue
            new = list(p.value or [])
            if new[: len(self._given)] != self._given:
                reason = (
                    'readings can only be added to (a calibration applied cannot be taken '
                    f'back): keep the {len(self._given)} given first, in order'
                )
                self.counters['parameter_updates_refused'] += 1
                self.get_logger().warning(f'refused readings = {new!r}: {reason}')
                return SetParametersResult(successful=False, reason=f'readings {reason}')
        return SetParametersResult(successful=True)

    def on_parameters(self, changed: Mapping[str, Any]) -> None:
        if 'readings' not in changed:
            return
        for text in list(changed['readings'])[len(self._given) :]:
            self._estimator.add_reading(core.parse_reading(text))
            self._given.append(text)
            self.counters['readings'] += 1
            self.get_logger().info(f'reading added: {text}')
        self._log_reading_errors()

    def _log_reading_errors(self) -> None:
        errors = self._estimator.reading_errors
        for line in errors[self._errors_seen :]:
            self.counters['reading_errors'] += 1
            self.get_logger().warning(f'reading not used: {line}')
        self._errors_seen = len(errors)

    # -- beats ----------------------------------------------------------------------------

    def _on_beat(self, data: bytes) -> None:
        msg = bm.typestore().deserialize_cdr(bytes(data), bm.BEAT_FEATURES)
        beat = bm.beat_record(msg)
        self.counters['beats'] += 1
        if self.counters['estimates'] and beat.onset_time < self._last_onset:
            self.counters['restarts'] += 1
            self.get_logger().warning(
                f'beat {beat.beat_index} at {beat.onset_time:.3f} s is earlier than the last '
                f'({self._last_onset:.3f} s): a new stream; the estimator starts over (with '
                'the readings parameter)'
            )
            self._estimator = self._make()
            self._errors_seen = 0
        stamp = bm.stamp_to_ns(msg.header.stamp)
        try:
            estimates = self._estimator.update([beat])
        except LimbBcgError as exc:  # e.g. a NaN onset: the beat is dropped, the node goes on
            self.counters['beats_refused'] += 1
            self.get_logger().warning(f'beat {beat.beat_index} refused: {exc}')
            return
        self._last_onset = beat.onset_time
        for est in estimates:
            self._pub.publish(
                bm.record_to_cdr(bm.BP_ESTIMATE, est, stamp_ns=stamp, frame_id=msg.header.frame_id)
            )
            self.counters['estimates'] += 1
            self.counters['valid_estimates' if est.valid else 'invalid_estimates'] += 1
        self._log_reading_errors()

    def finish(self) -> None:
        """The stream is over: the readings still waiting for beats are applied (or named)."""
        self._estimator.finish()
        self._log_reading_errors()

    def diagnostic_values(self) -> dict[str, str]:
        values = super().diagnostic_values()
        for name, (offset, scale, n) in sorted(self._estimator.calibration.items()):
            values[f'calibration {name}'] = f'offset {offset:.6g}, scale {scale:.6g}, {n} readings'
        return values


class MeasuredBpEstimatorNode(BpEstimatorNode):
    """Per-beat BP features from the measured beats (/measured/beats -> /measured/bp_estimate).

    The bp_estimator node under its own name, with the measured topics as defaults.
    """

    NAME = 'measured_bp_estimator'
    INPUT, OUTPUT = MEASURED_BEATS, MEASURED_BP_ESTIMATE


def main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(BpEstimatorNode, argv)


def measured_main(argv: Sequence[str] | None = None) -> int:
    from bcg_nodes.nodes.runner import run_node

    return run_node(MeasuredBpEstimatorNode, argv)


if __name__ == '__main__':
    sys.exit(main())
