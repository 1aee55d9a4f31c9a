"""The arm calibration block (``vehicle.calibration`` in configs/vehicle.yaml): the calibrated map D → w.

The map (docs/arm-model.md#motor-map), per section i with motor readings D_i (mm, logs' order):

    d_i = D_i − D0_i                                      # encoder offsets
    w_i = −Q(θ_i + ψ) · S_i · K_i · (d_i − c_i ⊙ P_i d_{i−1})

S_i = diag(sign) of the section's two motors, K_i = diag(1/r) of their effective radii, θ_i the angle of the
section's motor axes in the base disk, ψ the base rotation (a pure β offset), c_i the coupling of each motor to
the previous section's reading and P_i = S_i Q(θ_i)ᵀ Q(θ_{i−1}) S_{i−1} the previous section's reading expressed
in this section's motor axes (so c = 1 with equal radii is eq. (3): w_i = −(m_i − m_{i−1})).
This is w_map = −G·(D − D0) with G 6×6 block-lower-bidiagonal. Distal drag then moves a share κ_i of section
i+1's own-tendon term o_{i+1} = −G_{i+1,i+1}·d_{i+1} (its tendons' pull also bends the sections they pass) into
section i, keeping the distal tilt: w_i = w_map,i + κ_i o_{i+1} − κ_{i−1} o_i, i.e. w = −M·(D − D0) with
M = G + K·blockdiag(G) (``drag_from: map`` drives it by the whole mapped bend instead: M = (I + K)·G).
The defaults are the literal eq. (3) map (sign +1, angle 0, coupling 1, geometric radius, no drag, no lag); the
logs' own conventions are :data:`LOG_CONVENTIONS`.

Beyond the map, with memory: per-motor backlash (a play of ``deadband_mm``) and first-order lag (``lag_s``), and
per-section bend hysteresis (a 2-D play of ``hysteresis_deg`` on w_i: friction keeps the bend where it was last
pushed). For comparison with the IMUs only: a fixed delay of the IMU columns relative to the encoders and a small
mounting rotation of each end-disk IMU.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from aet_rt.config.base import ConfigModel

Sign = Literal[-1, 1]


class MotorCalibration(ConfigModel):
    """One motor of a section (first = the log's odd column, second = the even one)."""

    sign: Sign = 1
    offset_mm: float = Field(default=0.0, ge=-20.0, le=20.0)
    # None: the geometric tendon radius of the section (vehicle geometry) is used.
    effective_radius_mm: float | None = Field(default=None, ge=5.0, le=60.0)
    # Factor on the previous section's reading along this motor's axis (ignored for section 1; eq. (3): 1).
    coupling: float = Field(default=1.0, ge=0.0, le=1.5)
    # Backlash: total play between reel and tendon (the output follows once the reel has taken up half of it).
    deadband_mm: float = Field(default=0.0, ge=0.0, le=10.0)
    # First-order lag between the encoder reading and the section's bend.
    lag_s: float = Field(default=0.0, ge=0.0, le=2.0)


class ImuMount(ConfigModel):
    """Small rotation (rotation vector, degrees, disk frame) from the nominal IMU mounting to the real one."""

    tilt_x_deg: float = Field(default=0.0, ge=-20.0, le=20.0)
    tilt_y_deg: float = Field(default=0.0, ge=-20.0, le=20.0)
    yaw_deg: float = Field(default=0.0, ge=-45.0, le=45.0)


class SectionCalibration(ConfigModel):
    motors: tuple[MotorCalibration, MotorCalibration] = (MotorCalibration(), MotorCalibration())
    # Angle of this section's motor axes (first motor) in the base disk, degrees.
    motor_axes_deg: float = Field(default=0.0, ge=-360.0, le=360.0)
    # Friction hysteresis of the bend: the section keeps its bend until the map's w moves more than this away
    # (a 2-D play on w_i); the arm rests where it was last pushed, not where the map says (data/authors logs).
    hysteresis_deg: float = Field(default=0.0, ge=0.0, le=10.0)
    # Drag: the fraction of the next (distal) section's own-tendon bend this section takes on instead (the distal
    # tendons' pull also bends the sections they pass through). Unused on section 3.
    drag: float = Field(default=0.0, ge=-0.5, le=0.5)
    imu_mount: ImuMount = ImuMount()


class FitRecord(ConfigModel):
    """Where a calibration came from and how well it did on data it was not fitted to."""

    fitted_from: tuple[str, ...] = ()
    held_out: tuple[str, ...] = ()
    model: str = ""
    n_parameters: int = Field(default=0, ge=0)
    # Held-out tilt error (gravity-direction angle, degrees) per end disk, mean and p95.
    held_out_mean_deg: tuple[float, float, float] | None = None
    held_out_p95_deg: tuple[float, float, float] | None = None
    ideal_mean_deg: tuple[float, float, float] | None = None
    authors_mean_deg: tuple[float, float, float] | None = None
    # One standard deviation per fitted parameter, keyed by its path (e.g. "sections[1].motors[0].coupling"):
    # the formal one of the final fit, and the jackknife one over the leave-one-file-out fits (the honest one).
    std: dict[str, float] = Field(default_factory=dict)
    fold_std: dict[str, float] = Field(default_factory=dict)
    # Per held-out file: mean tilt error per disk, calibrated and the authors' solver.
    per_file_mean_deg: dict[str, tuple[float, float, float]] = Field(default_factory=dict)
    per_file_authors_deg: dict[str, tuple[float, float, float]] = Field(default_factory=dict)


class ArmCalibration(ConfigModel):
    """The calibrated motor map and sensor alignment of the arm; default = the ideal eq. (3) map."""

    sections: tuple[SectionCalibration, SectionCalibration, SectionCalibration] = (
        SectionCalibration(),
        SectionCalibration(),
        SectionCalibration(),
    )
    base_yaw_deg: float = Field(default=0.0, ge=-360.0, le=360.0)
    # What drives the distal drag: the distal section's mapped bend ("map") or only its own-tendon term ("own",
    # −G_ii·d_i: the tendon pull itself, not the bend the cumulative readings of the proximal motors imply).
    drag_from: Literal["map", "own"] = "own"
    # Delay of the IMU columns behind the encoder columns (positive: the IMU lags).
    imu_delay_s: float = Field(default=0.0, ge=-0.5, le=0.5)
    fit: FitRecord | None = None


def _log_section(angle: float) -> SectionCalibration:
    return SectionCalibration(
        motors=(MotorCalibration(sign=1), MotorCalibration(sign=-1)),
        motor_axes_deg=angle,
    )


# The column conventions of the authors' logs (data/authors), found from their logged (α, β): the second motor of
# each section counts the other way, and each section's motor pair is turned 90° from the previous one.
LOG_CONVENTIONS = ArmCalibration(sections=(_log_section(-90.0), _log_section(0.0), _log_section(90.0)))
