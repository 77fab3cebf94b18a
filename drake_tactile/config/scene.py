"""The scene's config: arm, five-pad gripper and the held object, and the plant's settings."""


import copyreg
from dataclasses import dataclass, field
from typing import ClassVar

from pydrake.multibody.plant import MultibodyPlantConfig

from drake_tactile.config.check import NONNEGATIVE, POSITIVE, Rule

MAX_OBJECT_MASS = 10.0
"""The heaviest object mass a config may ask for (the paper's units; its masses are at most
0.06). The grip holds at most 12.5 N in its strongest direction (``experiments/grip_limits.py``),
so anything above ~1.3 falls out of the hand at rest: masses up to 10 are allowed so that such
failures can be run and recorded (tests/test_run_failures.py), anything beyond is a typo."""
MASS = Rule(low=0.0, high=MAX_OBJECT_MASS)

@dataclass
class SceneConfig:
    """The physical scene: arm, five-pad gripper and the held object (see models/sdf/).

    Units are SI (m, s, N); masses are in the paper's units (the arm weighs 0.205, the
    largest ball 0.03, see models/sdf/lwr3.sdf).
    """
    RULES: ClassVar[dict] = {
        "pad_stiffness": POSITIVE, "pad_damping": NONNEGATIVE,
        "finger_preload": POSITIVE, "initial_mass": MASS, "mass_floor": POSITIVE, "settle_time": POSITIVE,
        "hinge_damping": Rule(low=0.0, high=10.0, sentinel=-1.0)}
    """What each field may hold (:class:`Rule`, checked by :func:`check_config`)."""
    HASH_OMITS_AT_DEFAULT: ClassVar[dict] = {"hinge_damping": -1.0}
    """Fields added after the caches were keyed (drake_tactile.config.config_hash)."""


    task: str = "ball"
    """``ball`` (a sphere) or ``dumbbell`` (a ball held, a second ball on a hinge)."""
    plant: MultibodyPlantConfig = field(default_factory=lambda: MultibodyPlantConfig(
        time_step=1e-3,
        contact_model="point",
        discrete_contact_approximation="sap",
        sap_near_rigid_threshold=0.0,
        use_sampled_output_ports=False,
    ))
    """The plant's settings (drake_tactile/scene.py says why each): a discrete SAP plant at
    1 ms (``plant.time_step``, also the control period), point contact,
    ``sap_near_rigid_threshold`` 0 (the default softens contact for light objects) and
    output ports that are not sampled (a latched measurement must see x_k at t_k)."""
    pad_stiffness: float = 1000.0
    """Each sensor pad's spring constant kappa [N/m] (its PD actuator's proportional gain)."""
    pad_damping: float = 3.0
    """Each pad's damping [N s/m] (the PD actuator's derivative gain)."""
    finger_preload: float = 2.0
    """Grip preload of each finger pad [N]; the palm pad gets twice this, so that the five
    preloads cancel (the fingers sit 30 deg past the equator: 4 * sin 30 deg = 2)."""
    initial_mass: float = 0.03
    """Object mass set when the scene is built (the context's default)."""
    mass_floor: float = 1e-6
    """A mass of exactly zero is singular in Drake: requested masses below this are
    raised to it (in ``scene.set_object_mass``, the only place a mass changes)."""
    settle_time: float = 0.3
    """Longest simulated time [s] the settle routine runs to bring pads and object to rest."""
    hinge_damping: float = -1.0
    """The damping [N m s/rad] of the object's passive hinge (a task whose object swings);
    -1: the SDF's (dumbbell 1e-4)."""

    @property
    def time_step(self) -> float:
        """The plant's (and the controllers') step [s]: ``plant.time_step``."""
        return self.plant.time_step


def _plant_config_from_fields(fields: dict) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(**fields)


def _reduce_plant_config(config: MultibodyPlantConfig):
    return _plant_config_from_fields, ({f.name: getattr(config, f.name) for f in type(config).__fields__},)


# pydrake's MultibodyPlantConfig does not pickle; configs cross process boundaries (worker pools).
copyreg.pickle(MultibodyPlantConfig, _reduce_plant_config)
