"""How the station measures the robot, and an external push on the held object."""


from dataclasses import dataclass, field
from typing import ClassVar

from drake_tactile.config.check import NONNEGATIVE, Rule

@dataclass
class SensingConfig:
    """How the station measures the robot (drake_tactile/sensing.py); the same model and
    parameters serve training data and test trials, and they key the data cache.

    ``model`` chooses the default of every field left at -1: ``ideal`` (the paper's
    simulated robot: exact joint positions, velocities and step accelerations; white torque
    and pad noise) or ``realistic`` (a real arm of the LWR-III class: quantised, noisy
    encoders; velocity and acceleration by causal filtered finite differences, so noisy and
    lagging; joint torque sensors with noise and a per-trial bias; pads with noise and a
    slow random-walk drift). An explicitly set field wins in either model. The "Sensing"
    section of docs/physics.md gives each realistic default's source.
    """
    RULES: ClassVar[dict] = {
        "model": Rule(choices=("ideal", "realistic")),
        **{name: Rule(low=0.0, sentinel=-1.0) for name in (
            "encoder_resolution_rad", "encoder_noise_std_rad", "velocity_cutoff_hz", "acceleration_cutoff_hz",
            "torque_noise_std", "torque_bias_std", "tactile_noise_std", "tactile_drift_std")},
        "joint_noise_scale": NONNEGATIVE, "tactile_noise_scale": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    model: str = "ideal"
    """``ideal`` or ``realistic``."""
    encoder_resolution_rad: float = -1.0
    """Joint position quantisation step [rad]; 0 = none (ideal). Realistic: 0.01 deg, the
    LWR-III's link-side joint position sensor."""
    encoder_noise_std_rad: float = -1.0
    """White noise on the joint positions before quantisation [rad]; ideal 0."""
    velocity_cutoff_hz: float = -1.0
    """Cutoff of the first-order low-pass on the backward difference of the measured
    positions that gives the velocity [Hz]; 0 = the exact velocity (ideal)."""
    acceleration_cutoff_hz: float = -1.0
    """Cutoff of the low-pass on the backward difference of the measured velocity that gives
    the step acceleration [Hz]; 0 = the exact step acceleration (v_{k+1} - v_k)/dt (ideal)."""
    torque_noise_std: float = -1.0
    """White noise of the joint torque sensors [N m]; ideal 1e-4."""
    torque_bias_std: float = -1.0
    """Std of each torque sensor's constant offset, drawn per trial from its seed [N m];
    ideal 0."""
    tactile_noise_std: float = -1.0
    """White noise of each pad reading [m] (kappa times it is a force); ideal 1e-6."""
    tactile_drift_std: float = -1.0
    """Random-walk drift of each pad reading [m / sqrt(s)]; ideal 0."""
    joint_noise_scale: float = 1.0
    """Multiplies every joint-side noise level (encoder noise and resolution, torque noise
    and bias): 1 = the model's values (for noise studies)."""
    tactile_noise_scale: float = 1.0
    """Multiplies the pads' noise and drift."""


@dataclass
class DisturbanceConfig:
    """An external force pushing the held object (station input ``object.external_force``,
    a world-frame force at the held body's centre): ``force_N`` from ``start_s`` for
    ``duration_s`` seconds of a test trial, zero otherwise (and by default). Each component
    within +-1000 N (the grip holds 6-12 N, docs/tools.md: a larger figure is a typo)."""
    RULES: ClassVar[dict] = {"force_N": Rule(low=-1e3, high=1e3, length=3), "start_s": NONNEGATIVE,
                              "duration_s": NONNEGATIVE, "hinge_offset_deg": Rule(low=-90.0, high=90.0)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    force_N: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    start_s: float = 0.0
    duration_s: float = 0.0
    hinge_offset_deg: float = 0.0
    """For an object that swings: its hinge this far from hanging at a test trial's start, the
    bar released there at rest (a swing the hand's path does not start; the training data
    start hanging). 0: hanging."""

    def active(self) -> bool:
        return self.duration_s > 0 and any(f != 0.0 for f in self.force_N)
