"""Diagnostics counters of the perception nodes and the multi-camera fusion bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from dia10_avoidance.core.perception.cloud_fusion import CloudFusion
from dia10_avoidance.core.perception.frame_counters import OK, WARN, FrameCounters


def test_counters_report_every_reason_and_the_period():
    c = FrameCounters(('encoding', 'step'))
    level, message, values = c.report(1.0)
    assert level == WARN and 'no input' in message
    assert dict(values)['dropped.encoding'] == '0' and dict(values)['dropped.step'] == '0'
    for ms in (1.0, 2.0, 3.0):
        c.received()
        c.published(ms, points=100)
    level, message, values = c.report(1.0)
    v = dict(values)
    assert level == OK and v['frames_out'] == '3' and v['processing_ms.p50'] == '2.000'
    assert v['last.points'] == '100'
    c.received()
    c.drop('step', 'step 7 does not fit')
    level, message, values = c.report(1.0)
    v = dict(values)
    assert level == WARN and '1 of 1 frames dropped' in message
    assert v['dropped.step'] == '1' and v['dropped'] == '1' and v['frames_in'] == '4'
    assert v['last_error'] == 'step: step 7 does not fit'
    with pytest.raises(KeyError):
        c.drop('nonsense')


def test_fusion_returns_the_other_inputs_fresh_clouds_only():
    fusion = CloudFusion(3, max_age_ns=100)
    a, b, c = (np.full((2, 3), float(k)) for k in range(3))
    assert fusion.update(0, 1000, a) == []
    assert fusion.oldest_ns == 1000
    got = fusion.update(1, 1050, b)
    assert len(got) == 1 and got[0] is a
    assert fusion.oldest_ns == 1000  # the fused cloud is as old as its oldest input
    got = fusion.update(2, 1120, c)  # a is 120 ns older: left out
    assert len(got) == 1 and got[0] is b
    assert fusion.oldest_ns == 1050
    assert [id(p) for p in fusion.update(0, 1130, np.zeros((0, 3)))] == [id(b), id(c)]
    with pytest.raises(ValueError):
        fusion.update(3, 0, a)


def test_counters_report_the_input_age_when_given():
    c = FrameCounters(('encoding',))
    c.received()
    c.published(1.0)
    assert not any(k.startswith('input_age_ms') for k, _ in c.report(1.0)[2])
    for age in (3.0, 5.0, 4.0):
        c.received()
        c.published(1.0, age, points=1)
    v = dict(c.report(1.0)[2])
    assert v['input_age_ms.p50'] == '4.000' and float(v['input_age_ms.p99']) <= 5.0
