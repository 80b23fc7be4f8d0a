"""IMU noise of a device file in the units and discretization each VIO expects.

A device file holds per-sample white-noise sigmas sigma_d at rate f and continuous
bias random walks sigma_w (unit/s/sqrt(Hz)). The continuous white-noise density is
sigma_c = sigma_d / sqrt(f) (unit/sqrt(Hz)). What each tool reads (checked in its
source, see docs/exports.md):

- Kalibr `imu.yaml`, OpenVINS `kalibr_imu_chain.yaml`: sigma_c and sigma_w (OpenVINS
  discretizes with its own dt).
- ORB-SLAM3 `IMU.Noise*`/`IMU.*Walk`: sigma_c and sigma_w; it multiplies the noise by
  sqrt(IMU.Frequency) and divides the walk by it itself (Tracking.cc).
- Basalt `accel_noise_std`/`*_bias_std`: sigma_c and sigma_w per axis (its
  `dicrete_time_*_noise_std` multiply by sqrt(imu_update_rate); the bias factor
  weighs by 1/(std sqrt(dt))).
- VINS-Fusion `acc_n`/`gyr_n`/`acc_w`/`gyr_w`: discrete values. Its midpoint
  propagation puts each step's noise in twice with weight dt/2 (variance
  acc_n^2 dt^2 / 2 per step), so acc_n = sqrt(2) sigma_d keeps its covariance equal
  to the continuous model's; the walk enters with weight dt (variance acc_w^2 dt^2
  per step), so acc_w = sigma_w sqrt(f).

Tools with one number per sensor get the largest of the three axes (conservative:
no axis is modelled less noisy than measured; the Kalibr export of `imu characterize`
too); Basalt and mobivio's device file keep the per-axis values; cross-axis
correlations are dropped everywhere.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..config import StrEnum
from ..errors import InputError
from ..noise import ImuNoiseModel


class NoiseFormat(StrEnum):
    KALIBR = "kalibr"
    OPENVINS = "openvins"
    VINS = "vins"
    ORBSLAM3 = "orbslam3"
    BASALT = "basalt"


class VinsConvention(StrEnum):
    """How the VINS-Fusion keys are made from the continuous values."""

    INTEGRATION = "integration"
    """Discrete values that make VINS-Fusion's midpoint propagation reproduce the
    continuous model's covariance: acc_n = sqrt(2) sigma_d, acc_w = sigma_w sqrt(f)."""
    CONTINUOUS = "continuous"
    """Kalibr's continuous values as they are: acc_n = sigma_c, acc_w = sigma_w."""


# What each file says about its numbers (its comment header; docs/exports.md)
CONVENTION_LINES = {
    NoiseFormat.KALIBR: [
        "Convention: continuous time (Kalibr's IMU noise model): noise density ="
        " per-sample sigma / sqrt(rate), random walk as is"
    ],
    NoiseFormat.OPENVINS: [
        "Convention: continuous time (Kalibr's keys): noise density = per-sample"
        " sigma / sqrt(rate), random walk as is; OpenVINS discretizes them itself"
    ],
    NoiseFormat.ORBSLAM3: [
        "Convention: continuous time: IMU.Noise* = noise density, IMU.*Walk = random"
        " walk; ORB-SLAM3 multiplies the noise by sqrt(IMU.Frequency) and divides"
        " the walk by it itself (Tracking.cc)"
    ],
}
VINS_CONVENTION_LINES = {
    VinsConvention.INTEGRATION: [
        "Convention 'integration': discrete values for VINS-Fusion's midpoint"
        " propagation (integration_base.h),",
        "acc_n = sqrt(2) x per-sample sigma, acc_w = random walk x sqrt(rate): its"
        " covariance is then the continuous model's.",
        "Not VINS-Fusion's presets: its EuRoC file (0.1, 0.01, 0.001, 0.0001, the"
        " same numbers in its configs for other IMUs)",
        "is hand-tuned (2.5-2.9x these white noises, 1/42 and 1/2.7 these walks"
        " for EuRoC). --convention continuous: Kalibr's values.",
    ],
    VinsConvention.CONTINUOUS: [
        "Convention 'continuous': Kalibr's continuous values as is, acc_n = noise"
        " density, acc_w = random walk.",
        "VINS-Fusion uses them per integration step: its covariance is then"
        " sqrt(2 rate) (white noise) and sqrt(rate) (walk)",
        "times smaller in sigma than the model's. Not VINS-Fusion's EuRoC preset"
        " either: that is EuRoC's values x 50, 59, 1/3, 5.2.",
    ],
}
BASALT_NOTE_KEY = "mobivio_note"  # JSON has no comments; Basalt reads value0 only
BASALT_CONVENTION_LINES = [
    "Convention: continuous time, per axis: accel_noise_std, gyro_noise_std = noise"
    " density (Basalt multiplies by sqrt(imu_update_rate)); accel_bias_std,"
    " gyro_bias_std = random walk",
    "Not Basalt's hand-tuned EuRoC preset (data/euroc_ds_calib.json: accel noise 8x,"
    " gyro noise 1.66x, accel walk 1/3, gyro walk 5.2x EuRoC's datasheet values)",
]


DEFAULT_FILE_NAMES = {
    NoiseFormat.KALIBR: "imu.yaml",
    NoiseFormat.OPENVINS: "kalibr_imu_chain.yaml",
    NoiseFormat.VINS: "vins_imu.yaml",
    NoiseFormat.ORBSLAM3: "orbslam3_imu.yaml",
    NoiseFormat.BASALT: "basalt_calib.json",
}

# OpenCV's FileStorage (ORB-SLAM3, VINS-Fusion, OpenVINS) wants this first line
OPENCV_HEADER = "%YAML:1.0\n"


@dataclass(frozen=True)
class ContinuousNoise:
    """Per-axis continuous-time values of one device (the common ground)."""

    rate_hz: float
    accel_density: np.ndarray  # (3,) m/s^2/sqrt(Hz)
    gyro_density: np.ndarray  # (3,) rad/s/sqrt(Hz)
    accel_random_walk: np.ndarray  # (3,) m/s^3/sqrt(Hz)
    gyro_random_walk: np.ndarray  # (3,) rad/s^2/sqrt(Hz)

    def scalar(self, name: str) -> float:
        """The largest axis, for tools that take one number per sensor (conservative:
        no axis gets less noise than measured)."""
        return float(np.max(getattr(self, name)))

    @property
    def anisotropic(self) -> bool:
        """True when a sensor's axes differ (a one-number export then loses them)."""
        return any(
            not np.allclose(v, v[0], rtol=1e-12, atol=0)
            for v in (
                self.accel_density,
                self.gyro_density,
                self.accel_random_walk,
                self.gyro_random_walk,
            )
        )


def continuous_noise(
    noise: ImuNoiseModel,
    inflate: float = 1.0,
    where: str = "device",
    require_walk: bool = True,
) -> ContinuousNoise:
    """Densities from the per-axis per-sample sigmas, times `inflate` (a full
    `covariance_per_sample` is not exported: no tool takes one).

    InputError when a random walk is missing (unless not `require_walk`): every tool
    needs one (a zero would freeze the bias, or divide by zero in Basalt).
    """
    if not (np.isfinite(inflate) and inflate > 0):
        raise InputError(f"--inflate {inflate:g}: must be a number > 0")
    for sensor, walk, unit in (
        ("accelerometer", noise.accel_random_walk, "m/s^3/sqrt(Hz)"),
        ("gyroscope", noise.gyro_random_walk, "rad/s^2/sqrt(Hz)"),
    ):
        if require_walk and np.any(walk <= 0):
            raise InputError(
                f"{where}: {sensor}.random_walk is missing or zero; the VIO exports"
                f" need the bias random walk ({unit}): add it to the device file"
            )
    root_f = np.sqrt(noise.rate_hz)
    return ContinuousNoise(
        rate_hz=float(noise.rate_hz),
        accel_density=inflate * noise.accel_sigma / root_f,
        gyro_density=inflate * noise.gyro_sigma / root_f,
        accel_random_walk=inflate * noise.accel_random_walk,
        gyro_random_walk=inflate * noise.gyro_random_walk,
    )


def _header(
    noise: ImuNoiseModel, what: str, extra: list[str] | None = None, prefix: str = "# "
) -> str:
    lines = [
        f"{what} for {noise.name}, written by mobivio export-noise",
        f"from per-sample sigmas at {noise.rate_hz:g} Hz; see docs/exports.md",
        *(extra or []),
    ]
    if noise.gravity_removed:
        lines.append(
            "WARNING: the device's accelerometer has gravity removed; these tools"
            " expect raw specific force"
        )
    return "".join(prefix + line + "\n" for line in lines)


def one_value_note(c: ContinuousNoise, tool: str, per_axis_in: str) -> list[str]:
    """Comment lines of a one-number-per-sensor export: which number (the largest
    axis) and, when the axes differ, their values and where they are kept."""
    lines = [
        f"One value per sensor ({tool} takes no per-axis values): the largest of the"
        " three axes,",
        f"conservative; the per-axis values are kept in {per_axis_in}.",
    ]
    if c.anisotropic:
        for name, key in (
            ("accelerometer_noise_density", "accel_density"),
            ("gyroscope_noise_density", "gyro_density"),
            ("accelerometer_random_walk", "accel_random_walk"),
            ("gyroscope_random_walk", "gyro_random_walk"),
        ):
            values = ", ".join(f"{x:.4g}" for x in getattr(c, key))
            lines.append(f"  per axis x, y, z: {name} [{values}]")
    return lines


def kalibr_imu_yaml(c: ContinuousNoise, topic: str = "/imu0") -> dict:
    """Kalibr `imu.yaml` mapping (continuous-time, the largest axis)."""
    return {
        "accelerometer_noise_density": c.scalar("accel_density"),
        "accelerometer_random_walk": c.scalar("accel_random_walk"),
        "gyroscope_noise_density": c.scalar("gyro_density"),
        "gyroscope_random_walk": c.scalar("gyro_random_walk"),
        "rostopic": topic,
        "update_rate": c.rate_hz,
    }


def openvins_imu_chain(c: ContinuousNoise, topic: str = "/imu0") -> dict:
    """OpenVINS `kalibr_imu_chain.yaml`: Kalibr's chain with identity intrinsics."""
    eye3 = np.eye(3).tolist()
    imu0 = {
        "T_i_b": np.eye(4).tolist(),
        **kalibr_imu_yaml(c, topic),
        "time_offset": 0.0,
        "model": "kalibr",
        "Tw": eye3,
        "R_IMUtoGYRO": eye3,
        "Ta": eye3,
        "R_IMUtoACC": eye3,
        "Tg": np.zeros((3, 3)).tolist(),
    }
    return {"imu0": imu0}


def vins_fusion_keys(
    c: ContinuousNoise, convention: VinsConvention = VinsConvention.INTEGRATION
) -> dict[str, tuple[float, str]]:
    """VINS-Fusion's values and their units: discrete for its integration (the
    sqrt(2): module docstring), or Kalibr's continuous values as is."""
    if convention is VinsConvention.CONTINUOUS:
        return {
            "acc_n": (c.scalar("accel_density"), "m/s^2/sqrt(Hz), noise density"),
            "gyr_n": (c.scalar("gyro_density"), "rad/s/sqrt(Hz), noise density"),
            "acc_w": (c.scalar("accel_random_walk"), "m/s^3/sqrt(Hz), random walk"),
            "gyr_w": (c.scalar("gyro_random_walk"), "rad/s^2/sqrt(Hz), random walk"),
        }
    root_f = np.sqrt(c.rate_hz)
    return {
        "acc_n": (
            float(np.sqrt(2.0) * c.scalar("accel_density") * root_f),
            "m/s^2, sqrt(2) x per-sample sigma (midpoint)",
        ),
        "gyr_n": (
            float(np.sqrt(2.0) * c.scalar("gyro_density") * root_f),
            "rad/s, sqrt(2) x per-sample sigma (midpoint)",
        ),
        "acc_w": (
            float(c.scalar("accel_random_walk") * root_f),
            "m/s^3, random walk x sqrt(rate)",
        ),
        "gyr_w": (
            float(c.scalar("gyro_random_walk") * root_f),
            "rad/s^2, random walk x sqrt(rate)",
        ),
    }


def orbslam3_keys(c: ContinuousNoise) -> dict[str, tuple[float, str]]:
    """ORB-SLAM3 settings and their units (continuous; it discretizes with
    IMU.Frequency)."""
    return {
        "IMU.NoiseGyro": (c.scalar("gyro_density"), "rad/s/sqrt(Hz)"),
        "IMU.NoiseAcc": (c.scalar("accel_density"), "m/s^2/sqrt(Hz)"),
        "IMU.GyroWalk": (c.scalar("gyro_random_walk"), "rad/s^2/sqrt(Hz)"),
        "IMU.AccWalk": (c.scalar("accel_random_walk"), "m/s^3/sqrt(Hz)"),
        "IMU.Frequency": (c.rate_hz, "Hz"),
    }


def basalt_calibration(c: ContinuousNoise) -> dict:
    """Basalt calibration JSON (IMU part, per axis; cameras left empty to be merged
    with basalt_calibrate's output)."""
    return {
        "value0": {
            "T_imu_cam": [],
            "intrinsics": [],
            "resolution": [],
            "vignette": [],
            "calib_accel_bias": [0.0] * 9,
            "calib_gyro_bias": [0.0] * 12,
            "imu_update_rate": c.rate_hz,
            "accel_noise_std": [float(x) for x in c.accel_density],
            "gyro_noise_std": [float(x) for x in c.gyro_density],
            "accel_bias_std": [float(x) for x in c.accel_random_walk],
            "gyro_bias_std": [float(x) for x in c.gyro_random_walk],
            "cam_time_offset_ns": 0,
        }
    }


class _OpenCvDumper(yaml.SafeDumper):
    """YAML that OpenCV's FileStorage parses: no anchors (repeated values are written
    out) and block sequences indented under their key."""

    def ignore_aliases(self, data: object) -> bool:
        return True

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> None:
        super().increase_indent(flow, False)


def _nested_yaml(data: dict) -> str:
    return yaml.dump(
        data, Dumper=_OpenCvDumper, sort_keys=False, default_flow_style=None
    )


def opencv_real(value: float) -> str:
    """A float OpenCV's FileStorage reads as real, not int (ORB-SLAM3 refuses an
    int `IMU.Frequency: 200`): always a decimal point."""
    text = f"{value:.9g}"
    if "." in text or "n" in text:  # nan, inf
        return text
    mantissa, _, exponent = text.partition("e")
    return mantissa + ".0" + (f"e{exponent}" if exponent else "")


def _keys_yaml(keys: dict[str, tuple[float, str]]) -> str:
    width = max(len(k) for k in keys)
    return "".join(
        f"{k + ':':{width + 1}} {opencv_real(v)}  # {unit}\n"
        for k, (v, unit) in keys.items()
    )


def export_noise(
    noise: ImuNoiseModel,
    fmt: NoiseFormat,
    inflate: float = 1.0,
    where: str = "device",
    convention: VinsConvention | None = None,
) -> str:
    """The text of one export (a whole file for Kalibr, OpenVINS and Basalt; the
    keys to paste into the tool's settings for VINS-Fusion and ORB-SLAM3), with the
    convention its numbers follow stated in it. `convention` is VINS-Fusion's only
    (default integration); InputError for another format."""
    if convention is not None and fmt is not NoiseFormat.VINS:
        raise InputError(
            f"--convention {convention.value}: only --format vins has a choice of"
            f" convention ({fmt.value}'s is fixed: docs/exports.md)"
        )
    c = continuous_noise(noise, inflate, where)
    note = f" (inflated x{inflate:g})" if inflate != 1.0 else ""
    kept = f"the device file ({where})"
    if fmt is NoiseFormat.KALIBR:
        lines = CONVENTION_LINES[fmt] + one_value_note(c, "Kalibr", kept)
        return _header(noise, "Kalibr imu.yaml" + note, lines) + yaml.safe_dump(
            kalibr_imu_yaml(c), sort_keys=False
        )
    if fmt is NoiseFormat.OPENVINS:
        lines = CONVENTION_LINES[fmt] + one_value_note(c, "OpenVINS", kept)
        return (
            OPENCV_HEADER
            + _header(noise, "OpenVINS kalibr_imu_chain.yaml" + note, lines)
            + _nested_yaml(openvins_imu_chain(c))
        )
    if fmt is NoiseFormat.VINS:
        conv = convention or VinsConvention.INTEGRATION
        lines = VINS_CONVENTION_LINES[conv] + one_value_note(c, "VINS-Fusion", kept)
        return (
            OPENCV_HEADER
            + _header(noise, f"VINS-Fusion IMU keys ({conv.value})" + note, lines)
            + _keys_yaml(vins_fusion_keys(c, conv))
        )
    if fmt is NoiseFormat.ORBSLAM3:
        lines = CONVENTION_LINES[fmt] + one_value_note(c, "ORB-SLAM3", kept)
        return (
            OPENCV_HEADER
            + _header(noise, "ORB-SLAM3 IMU settings (continuous)" + note, lines)
            + _keys_yaml(orbslam3_keys(c))
        )
    assert fmt is NoiseFormat.BASALT
    head = _header(noise, "Basalt calibration (IMU part)" + note, prefix="")
    data = basalt_calibration(c)
    data[BASALT_NOTE_KEY] = head.splitlines() + BASALT_CONVENTION_LINES
    return json.dumps(data, indent=4) + "\n"


def with_rate(noise: ImuNoiseModel, rate_hz: float | None) -> ImuNoiseModel:
    """The same sensor at another rate (same densities), or unchanged."""
    if rate_hz is None:
        return noise
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"--rate {rate_hz:g}: must be a rate in Hz > 0")
    return noise.at_rate(rate_hz)


def default_output(fmt: NoiseFormat, out_dir: Path) -> Path:
    """Where an export goes when OUT is a folder."""
    return Path(out_dir) / DEFAULT_FILE_NAMES[fmt]
