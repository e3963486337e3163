"""Transport-fault injection (VoltageLink) and sensor noise: semantics and the loop's tolerance."""

import numpy as np
import pytest

from mr_adaptive_control.core.plant import VoltageLink
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.scenario import EL_CENTRO, run_scenario


def test_link_delays_by_whole_samples_and_holds_before_the_first_arrival():
    """A command sent at sample k acts at k + delay; before that the initial value holds."""
    link = VoltageLink(delay=2)
    link.reset(initial=0.5)
    assert [link.transmit(v) for v in (1.0, 2.0, 3.0, 4.0)] == [0.5, 0.5, 1.0, 2.0]


def test_link_drops_at_the_configured_rate_and_holds_the_last_command():
    """About 5 % of 20000 commands are lost (seeded); a lost command leaves the last one."""
    link = VoltageLink(drop=0.05, seed=3)
    out = [link.transmit(float(k)) for k in range(20000)]
    assert 0.04 < link.dropped / 20000 < 0.06
    held = [k for k in range(1, 20000) if out[k] != float(k)]
    assert len(held) == link.dropped - (out[0] != 0.0)
    assert all(out[k] == out[k - 1] for k in held)


@pytest.mark.parametrize('kwargs', [{'delay': -1}, {'delay': 1.5}, {'drop': 1.0},
                                    {'drop': float('nan')}])
def test_link_rejects_bad_settings(kwargs):
    """Negative/fractional delay and drop outside [0, 1) raise ConfigError."""
    with pytest.raises(ConfigError):
        VoltageLink(**kwargs)


@pytest.mark.parametrize('fault', [{'fault.voltage_delay': 3}, {'fault.voltage_drop': 0.05}])
def test_adaptive_loop_tolerates_delay_and_loss(fault):
    """3 samples of delay or 5 % lost voltages: RMS accelerations within 10 % of nominal."""
    nominal = run_scenario('adaptive', dict(EL_CENTRO))[2]['rms_abs_accel']
    faulty = run_scenario('adaptive', dict(EL_CENTRO, **fault))[2]['rms_abs_accel']
    assert np.all(np.array(faulty) < 1.1 * np.array(nominal)), (faulty, nominal)


def test_histories_hold_the_true_response_when_sensors_are_noisy():
    """With sensor noise the recorded response is the plant's truth, not the measurement."""
    _, result, _ = run_scenario('passive-off', dict(EL_CENTRO, **{'noise.abs_acc': 1.0}), 2.0)
    _, clean, _ = run_scenario('passive-off', dict(EL_CENTRO), 2.0)
    # passive-off ignores the measurement, so the true response must be unchanged
    assert np.array_equal(result.abs_acc, clean.abs_acc)
