import gtsam
import numpy as np

from backend.vio.noise_model import NoiseConfig, preintegration_params
from backend.vio.preintegration import integrate, preintegrate
from frontend.geometry import log_so3
from frontend.noise import ImuNoiseModel
from frontend.sim import SimulatorConfig, simulate
from frontend.sim.simulate import ImuSimConfig
from frontend.types import ImuSamples

NOISE = ImuNoiseModel(
    rate_hz=200.0, accel_sigma=np.full(3, 0.02), gyro_sigma=np.full(3, 1e-3)
)


def scenario_samples(rate_hz: float, duration_s: float):
    """gtsam.ConstantTwistScenario + ScenarioRunner-style exact measurements."""
    scenario = gtsam.ConstantTwistScenario(
        np.array([0.1, 0.3, 0.5]), np.array([1.0, 0.2, 0.0])
    )
    params = gtsam.PreintegrationParams.MakeSharedU(9.81)
    runner = gtsam.ScenarioRunner(
        scenario, params, 1.0 / rate_hz, gtsam.imuBias.ConstantBias()
    )
    t = np.arange(0, duration_s + 1e-9, 1.0 / rate_hz)
    gyro = np.array([runner.actualAngularVelocity(ti) for ti in t])
    accel = np.array([runner.actualSpecificForce(ti) for ti in t])
    return scenario, ImuSamples(t, gyro, accel)


def pose_error(pred: gtsam.NavState, truth: gtsam.NavState) -> tuple[float, float]:
    dp = np.linalg.norm(pred.pose().translation() - truth.pose().translation())
    dr = np.linalg.norm(
        log_so3(pred.pose().rotation().matrix().T @ truth.pose().rotation().matrix())
    )
    return float(dp), float(dr)


def test_matches_gtsam_scenario_runner():
    """Our interval preintegration equals GTSAM's own ScenarioRunner on a constant
    twist."""
    scenario, imu = scenario_samples(200.0, 2.0)
    zero = gtsam.imuBias.ConstantBias()
    runner = gtsam.ScenarioRunner(
        scenario, gtsam.PreintegrationParams.MakeSharedU(9.81), 1 / 200.0, zero
    )
    reference = runner.predict(runner.integrate(1.0, zero, False), zero)
    params = preintegration_params(NoiseConfig(), NOISE)
    ours = preintegrate(params, imu, 0.0, 1.0, zero).predict(
        scenario.navState(0.0), zero
    )
    dp, dr = pose_error(ours, reference)
    assert dp < 1e-9 and dr < 1e-12
    dp, dr = pose_error(ours, scenario.navState(1.0))
    assert dp < 1e-3 and dr < 1e-9  # GTSAM's first-order position integration


def test_interval_split_at_arbitrary_times_composes():
    scenario, imu = scenario_samples(48.53, 3.0)
    params = preintegration_params(NoiseConfig(), NOISE)
    zero = gtsam.imuBias.ConstantBias()
    state = scenario.navState(0.3137)
    for t0, t1 in ((0.3137, 0.9001), (0.9001, 1.6663)):
        state = preintegrate(params, imu, t0, t1, zero, 8).predict(state, zero)
    whole = preintegrate(params, imu, 0.3137, 1.6663, zero, 8).predict(
        scenario.navState(0.3137), zero
    )
    dp, dr = pose_error(state, whole)
    assert (
        dp < 1e-4 and dr < 1e-7
    )  # split or not: same to first-order integration error
    dp, _ = pose_error(state, scenario.navState(1.6663))
    assert dp < 1e-2  # 1.35 s at 48.53 Hz: GTSAM first-order error, a few mm


def test_substeps_reduce_first_order_error_on_handheld_motion(tablet_noise):
    conf = SimulatorConfig(duration_s=8.0, seed=2, imu=ImuSimConfig(use_noise=False))
    sim = simulate(conf, tablet_noise)
    imu = sim.imu.samples
    params = preintegration_params(NoiseConfig(), tablet_noise)
    zero = gtsam.imuBias.ConstantBias()
    errors = {}
    for substeps in (1, 8):
        errs = []
        for t0 in (3.0, 4.5, 6.0):
            s = sim.motion.state(np.array([t0, t0 + 1.0]))
            start = gtsam.NavState(gtsam.Pose3(s.world_from_body[0]), s.velocity[0])
            pred = preintegrate(params, imu, t0, t0 + 1.0, zero, substeps).predict(
                start, zero
            )
            errs.append(
                np.linalg.norm(pred.pose().translation() - s.world_from_body[1, :3, 3])
            )
        errors[substeps] = np.mean(errs)
    assert errors[8] < 0.5 * errors[1]
    assert errors[8] < 5e-3


def test_noise_model_consistency_on_real_data():
    """EuRoC V1_01 in flight, ground-truth biases, 25 disjoint windows of 0.5 s: the
    noise measured on the vehicle at rest (rotors on, configs/devices/
    euroc_mav_rotors.yaml) is consistent in position from both sides (mean NEES
    measured 4.14, inside the 99.73 % band of the mean of 25 independent chi^2(3),
    [1.74, 4.68]; its rotation, 1.01, is underconfident), the datasheet is
    overconfident (measured 36.5, bound 12), so is the rotors model / 10 (33.0; the
    ground-truth error caps it); the rest model of `rest_noise_model` is far above
    the datasheet. Fails if the vibration is lost from the measured model (NEES 36),
    if it were 2x too large in sigma (NEES ~1) or the datasheet were consistent."""
    from backend.evaluation.consistency import (
        ConsistencyConfig,
        rest_noise_model,
        window_nees,
    )
    from backend.resources import device_path
    from frontend.datasets import load_sequence
    from frontend.datasets.device import load_device

    from .conftest import shared

    seq = load_sequence(shared("euroc/V1_01_micro"))
    datasheet = load_device(device_path("euroc_adis16448"))
    rotors = load_device(device_path("euroc_mav_rotors"))
    measured, rest_s = rest_noise_model(seq, datasheet, tau_s=0.25)
    assert rest_s > 3.0
    # rotor vibration: far above the datasheet's white noise
    assert np.all(measured.accel_sigma > 3 * datasheet.accel_sigma)
    gt = seq.ground_truth
    starts = np.linspace(gt.timestamps[0] + 8, gt.timestamps[-1] - 6, 25)
    starts = gt.timestamps[np.searchsorted(gt.timestamps, starts)]

    assert np.diff(starts).min() > 0.5  # disjoint: independent windows

    def mean_nees(model, inflation):
        params = preintegration_params(NoiseConfig(inflation=inflation), model)
        w = window_nees(ConsistencyConfig(), params, seq, 0.5, starts)
        return w.nees()[:, 0].mean()

    from scipy.stats import chi2

    lo, hi = chi2.ppf([0.00135, 0.99865], 3 * 25) / 25  # [1.74, 4.68]
    assert lo < mean_nees(rotors, 1.0) < hi  # measured 4.14
    assert mean_nees(datasheet, 1.0) > 12.0
    assert mean_nees(rotors, 0.1) > 11.0


def test_extending_a_preintegration_across_frames_equals_one_pass():
    """The estimator extends a keyframe's preintegration frame by frame. That adds a
    knot at each frame time on the same interpolated signal: on a constant twist
    (GTSAM's scenario as the truth) it is as close to the truth as one pass, and the
    two differ by far less than their first-order error."""
    scenario, imu = scenario_samples(48.53, 2.0)
    params = preintegration_params(NoiseConfig(), NOISE)
    zero = gtsam.imuBias.ConstantBias()
    frames = [0.2, 0.2333, 0.2667, 0.3, 0.3333, 0.5, 0.9]
    pim = preintegrate(params, imu, frames[0], frames[1], zero, 4)
    for t0, t1 in zip(frames[1:-1], frames[2:], strict=True):
        integrate(pim, imu, t0, t1, 4)
    assert abs(pim.deltaTij() - (frames[-1] - frames[0])) < 1e-12
    start, truth = scenario.navState(frames[0]), scenario.navState(frames[-1])
    extended = pim.predict(start, zero)
    one_pass = preintegrate(params, imu, frames[0], frames[-1], zero, 4)
    dp_one, _ = pose_error(one_pass.predict(start, zero), truth)
    dp_ext, dr_ext = pose_error(extended, truth)
    dp, dr = pose_error(extended, one_pass.predict(start, zero))
    # measured: 1.78 mm (one pass) and 1.63 mm (extended) from the truth, 0.15 mm apart
    assert dp_ext <= dp_one + 1e-9 and dp_one < 5e-3 and dr_ext < 1e-9
    assert dp < 0.25 * dp_one and dr < 1e-12
    # the prediction that stopped at the previous frame is 0.4 s short: it fails this
    short = preintegrate(params, imu, frames[0], frames[-2], zero, 4)
    assert pose_error(short.predict(start, zero), truth)[0] > 0.1
