"""Hand paths, their inverse kinematics, the training PID, excited copies and data collection."""


from dataclasses import dataclass, field
from typing import ClassVar

from drake_tactile.config.check import NONNEGATIVE, POSITIVE, Rule

@dataclass
class EightConfig:
    """The ball task's figure-8 (paper Fig. 1) in the vertical plane x = center[0], in front
    of the robot: y = s W sin(2u), z = center[2] + s H sin(u) for size scale s, u one turn.
    The big eight (s = 1) is 2W wide and 2H tall; the motion starts and ends at the lowest
    point (u = -pi/2), so the peak of the speed profile falls on the top lobe's tip, the
    sharpest turn (largest hand acceleration)."""
    RULES: ClassVar[dict] = {"center": Rule(length=3), "half_width": POSITIVE, "half_height": POSITIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    center: list[float] = field(default_factory=lambda: [0.55, 0.0, 0.55])
    """Centre (crossing point) of the eight in world coordinates [m]."""
    half_width: float = 0.07
    """W: half the width (lateral, world y) of the big eight [m]."""
    half_height: float = 0.36
    """H: half the height (world z) of the big eight [m]."""
    start_phase: float = -1.5707963267948966
    """Curve parameter u where the motion starts and ends (-pi/2: the bottom tip)."""


@dataclass
class LineConfig:
    """The dumbbell task's horizontal line (paper Fig. 5/13): the hand swings along world x,
    x = x_center + A sin(phi), phi from 0 to 2 pi periods, at lateral offset y and height z.
    Along x at y = 0.2 the line lies within 15-30 deg of the arm's vertical plane, so the
    hand's acceleration swings the dumbbell about its hinge (the grasp frame's +y, parallel
    to the pitch axes)."""
    RULES: ClassVar[dict] = {"amplitude": POSITIVE, "periods": POSITIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    x_center: float = 0.55
    """Centre of the swing along world x [m]."""
    y: float = 0.2
    """Lateral offset of the line (world y) [m]."""
    amplitude: float = 0.2
    """A: half the swing's length [m]."""
    periods: float = 2.0
    """Swing periods during the motion."""


@dataclass
class TrajectoryConfig:
    """Desired hand paths, their timing, and the inverse kinematics (trajectories.py).

    A trajectory is named by a number: for the ball task the size scale of the big eight
    (0.9, 0.95, 1.0 in the paper; any scale the workspace allows works), for the dumbbell
    task the height z of the line [m]. Names 'small'/'medium'/'big' and 'low'/'middle'/'high'
    are the paper's three."""
    RULES: ClassVar[dict] = {
        "time_step": POSITIVE, "motion_steps": Rule(low=2, high=10**6), "ball_hold_steps": Rule(low=0, high=10**6),
        "dumbbell_hold_steps": Rule(low=0, high=10**6), "ball_sizes": Rule(low=0.0, open=True, min_length=1),
        "dumbbell_heights": Rule(min_length=1), "ik_tolerance": POSITIVE, "ik_damping": NONNEGATIVE,
        "ik_max_iterations": Rule(low=1), "elbow_guess": Rule(length=3), "reach_margin": NONNEGATIVE,
        "min_elbow_angle": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    time_step: float = 1e-3
    """Control step [s] of the planned joint trajectory; must equal ``scene.plant.time_step``
    (``experiment.resolve`` checks)."""
    motion_steps: int = 5000
    """Steps of motion (one eight, or the swing's periods) [paper: 5000]."""
    ball_hold_steps: int = 0
    """Steps of holding still after the figure-8."""
    dumbbell_hold_steps: int = 1000
    """Steps of holding still after the swing [paper: 1000]."""
    eight: EightConfig = field(default_factory=EightConfig)
    line: LineConfig = field(default_factory=LineConfig)
    ball_sizes: list[float] = field(default_factory=lambda: [0.9, 0.95, 1.0])
    """The ball task's three trajectories (small, medium, big eight)."""
    dumbbell_heights: list[float] = field(default_factory=lambda: [0.45, 0.55, 0.65])
    """The dumbbell task's three trajectories: line heights z [m] (low, middle, high)."""
    ik_tolerance: float = 1e-9
    """Damped-least-squares IK stops when the hand position error is below this [m];
    a point not reached within 1e-6 m is an error."""
    ik_damping: float = 1e-6
    """lambda^2 of the damped least squares step dq = J^T (J J^T + lambda^2 I)^-1 e."""
    ik_max_iterations: int = 200
    """Iterations allowed per point."""
    elbow_guess: list[float] = field(default_factory=lambda: [0.0, 0.2, 1.6])
    """Initial guess of the first point's IK: the elbow-bent (q_elbow > 0, elbow above the
    shoulder-hand line) branch; later points warm-start from their predecessor."""
    reach_margin: float = 0.03
    """A hand point must lie in [|L1 - L2| + margin, L1 + L2 - margin] from the shoulder
    (L1 upper arm, L2 elbow to grasp centre) [m]: the straight and folded arm are singular."""
    min_elbow_angle: float = 0.1
    """|q_elbow| must stay above this [rad] (away from the straight-arm singularity)."""


@dataclass
class PidConfig:
    """Drake ``PidController`` gains on the three active joints (yaw, shoulder, elbow), used
    to record the training data (paper 6.4: P gain high enough to follow the paths; I
    initialised to hold the arm against gravity, otherwise negligible). The composite test
    controller uses 1 % (ball) / 4 % (dumbbell) of kp and kd.

    Chosen for the light arm (0.205 + up to 0.06 object): kp = 2000 N m/rad (joint natural
    frequencies ~ 200-600 rad/s); kd = 3 N m s/rad damps it while keeping kd dt / I_min below
    the explicit-discretisation limit 2 at dt = 1 ms (kd = 6 chattered with the heavy
    dumbbell: period-2 torque oscillation of +-20 N m); ki = 50 N m/(rad s). Measured hand
    tracking (grasp-frame origin) on the full paths: RMSE 0.02-0.1 mm, max < 0.3 mm at
    m = 0.005 ... 0.06 (bound tested: RMSE < 1 mm, max < 2 mm; tests/test_pid.py)."""
    RULES: ClassVar[dict] = {"kp": Rule(low=0.0, length=3), "ki": Rule(low=0.0, length=3), "kd": Rule(low=0.0, length=3)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    kp: list[float] = field(default_factory=lambda: [2000.0, 2000.0, 2000.0])
    """Proportional gains [N m/rad]."""
    ki: list[float] = field(default_factory=lambda: [50.0, 50.0, 50.0])
    """Integral gains [N m/(rad s)]; the integral starts at tau_hold / ki."""
    kd: list[float] = field(default_factory=lambda: [3.0, 3.0, 3.0])
    """Derivative gains [N m s/rad]."""


@dataclass
class ExcitationConfig:
    """Persistent excitation of training trajectories (beyond the paper; data.py,
    trajectories.excited_trajectory).

    An excited copy of a training trajectory adds to every joint a smooth multisine,
    sum_f (acc / (2 pi f)^2) sin(2 pi f t + phase), faded in and out over ``ramp_s`` (so the
    motion still starts and ends at rest); joint j uses the frequencies times
    (1 + joint_spread j), phases are seeded. With the paper's data alone (two PID-tracked
    eights) the joint acceleration is almost a function of (q, v), so a learned torque map
    cannot tell the arm's inertia apart (measured: its d tau / d vdot is 0.4-16 % of Drake's
    mass matrix) and the torque-based mass estimate destabilises the composite loop.
    The high frequencies keep the copies within ~2 mrad of the path in q while their
    accelerations vary by several rad/s^2."""
    RULES: ClassVar[dict] = {"acc": NONNEGATIVE, "freqs_hz": Rule(low=0.0, open=True, min_length=1), "joint_spread": NONNEGATIVE,
                              "ramp_s": POSITIVE, "seed": NONNEGATIVE}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    acc: float = 2.0
    """Acceleration amplitude of each sine [rad/s^2]."""
    freqs_hz: list[float] = field(default_factory=lambda: [4.1, 5.3, 6.7])
    """Sine frequencies [Hz] (of joint 0; see joint_spread)."""
    joint_spread: float = 0.13
    """Joint j's frequencies are freqs_hz * (1 + joint_spread * j) (decorrelates joints)."""
    ramp_s: float = 0.3
    """Fade-in and fade-out time (sin^2 window) [s]."""
    seed: int = 0
    """Seed of the phases (with the copy index and the trajectory)."""


@dataclass
class DataConfig:
    """Training-data collection under PID control (data.py, paper 6.5)."""
    RULES: ClassVar[dict] = {"max_steps": NONNEGATIVE, "workers": Rule(low=1, high=256)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""


    max_steps: int = 0
    """If > 0, simulate only the first max_steps steps of each trajectory (short test runs
    at the real speed); 0 = the whole trajectory."""
    workers: int = 2
    """Parallel worker processes (the machine has 2 cores)."""
    excitation: ExcitationConfig = field(default_factory=ExcitationConfig)
    """The signal of excited trajectory copies (how many a map uses: LearningConfig)."""
