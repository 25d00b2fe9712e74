"""The data checked against the model's sensor setup: frame rate and gravity axis."""

from __future__ import annotations

import numpy as np
import pytest

from vsvio.conventions import imu_samples
from vsvio.data.sequence import Sequence
from vsvio.errors import EvaluationError
from vsvio.evaluate.sensor_check import KITTI_SETUP, fit_sequence, gravity_axis, subsample


def _sequence(n: int, rate: float, gravity=(0.0, 0.0, 9.81)) -> Sequence:
    m = imu_samples(n)
    imu = np.zeros((m, 6))
    imu[:, :3] = gravity
    imu[:, 3] = np.arange(m)  # marks each sample, to check which ones are kept
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n)
    return Sequence("S", [], imu, np.arange(n) / rate, poses)


def test_twenty_hz_is_resampled_exactly_to_the_model_ten():
    seq, note = fit_sequence(_sequence(95, 20.0), KITTI_SETUP)
    assert len(seq) == 48 and "20 Hz frames resampled to the model's 10 Hz" in note
    np.testing.assert_allclose(np.diff(seq.timestamps), 0.1)
    assert seq.poses[:, 0, 3].tolist() == list(range(0, 95, 2))
    # the IMU samples of the new gaps are the old ones at the same times: every 2nd
    assert seq.imu[:, 3].tolist() == list(range(0, 941, 2)) and seq.imu.shape == (471, 6)


def test_subsample_of_an_even_count_drops_the_unpaired_last_frame():
    seq = subsample(_sequence(10, 20.0), 2)
    assert len(seq) == 5 and seq.imu.shape == (41, 6)


def test_a_rate_that_is_no_multiple_is_refused_with_the_flag():
    with pytest.raises(EvaluationError, match="frames at 15 Hz, but the model was trained at "
                       "10 Hz; re-import it with --frame-rate 10"):  # fmt: skip
        fit_sequence(_sequence(30, 15.0), KITTI_SETUP)
    same, note = fit_sequence(_sequence(30, 10.0), KITTI_SETUP)
    assert len(same) == 30 and note is None


def test_gravity_on_another_axis_is_refused_with_the_flag():
    """EuRoC's IMU has gravity on +x: --imu-frame vehicle turns it onto +z."""
    assert gravity_axis(_sequence(5, 10.0, (9.8, 0.1, -0.3)).imu) == "+x"
    assert gravity_axis(_sequence(5, 10.0, (1.0, 1.0, 1.0)).imu) is None  # not gravity
    with pytest.raises(EvaluationError, match="gravity is along \\+x of its IMU, but the model "
                       "was trained with gravity along \\+z.*add --imu-frame vehicle"):  # fmt: skip
        fit_sequence(_sequence(30, 10.0, (9.8, 0.0, 0.0)), KITTI_SETUP)


def test_the_measured_setup_takes_the_median_rate_and_the_majority_gravity_axis():
    from vsvio.evaluate.sensor_check import checkpoint_setup, measured_setup

    drives = [_sequence(20, 20.0, (9.81, 0, 0)), _sequence(20, 20.0, (9.81, 0, 0)),
              _sequence(20, 10.0, (0, 0, 9.81))]  # fmt: skip
    setup = measured_setup(drives)
    assert (setup.frame_rate, setup.gravity) == (20.0, "+x")
    # what training records is what run and evaluate read back
    assert checkpoint_setup({"sensor": setup.to_dict()}) == setup
    # a drive whose accelerometer shows no clear gravity leaves KITTI's axis
    assert measured_setup([_sequence(20, 10.0, (0, 0, 0))]).gravity == "+z"
