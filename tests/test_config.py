"""config: dotted overrides and the per-map excited-copy counts."""

import pytest

from drake_tactile.config import ExperimentConfig, LearningConfig, apply_override


def test_apply_override():
    cfg = ExperimentConfig()
    apply_override(cfg, "learning.torque.init_D=30")
    apply_override(cfg, "learning.torque_excited_copies=0")
    apply_override(cfg, "data.excitation.freqs_hz=[3, 4]")
    apply_override(cfg, "control.kalman.Q0=1e-12")  # YAML 1.1 would read a string
    assert cfg.control.kalman.Q0 == 1e-12
    assert cfg.learning.torque.init_D == 30.0 and isinstance(cfg.learning.torque.init_D, float)
    assert cfg.learning.torque_excited_copies == 0 and cfg.data.excitation.freqs_hz == [3, 4]
    with pytest.raises(ValueError, match="no field 'nope'"):
        apply_override(cfg, "learning.nope=1")
    with pytest.raises(ValueError, match="trials: expected an integer"):
        apply_override(cfg, "trials=many")
    with pytest.raises(ValueError, match="key=value"):
        apply_override(cfg, "trials")


def test_excited_copies_per_map():
    from drake_tactile.resolve import resolve
    lc = LearningConfig()
    # -1: the task's validated default, filled in by resolve (docs/defaults.md)
    with pytest.raises(ValueError, match="torque_excited_copies"):
        lc.excited_copies("torque")
    for task, n, n_direct in (("ball", 2, 1), ("dumbbell", 4, 0)):
        r = resolve(ExperimentConfig(task=task)).learning
        assert (r.excited_copies("torque"), r.excited_copies("sensor"), r.excited_copies("direct")) == (n, n, n_direct)
    cfg = ExperimentConfig(task="dumbbell")
    cfg.learning.sensor_excited_copies = 1
    r = resolve(cfg).learning
    assert (r.torque_excited_copies, r.sensor_excited_copies) == (4, 1)
    assert cfg.learning.torque_excited_copies == -1  # the caller's config is left as it was
    lc.sensor_excited_copies = -2
    with pytest.raises(ValueError, match="sensor_excited_copies"):
        lc.with_task_defaults({"sensor": 2}).excited_copies("sensor")


def test_a_knob_added_later_keeps_the_keys_while_at_its_default():
    # SceneConfig.hinge_damping came after the caches were keyed: at its default the hashed
    # text is the scene's YAML without it (every data key, and the recorded noise seeds that
    # derive from it, as before); any other value is a new key.
    import hashlib

    from drake_tactile.config import SceneConfig, config_hash, dump_config

    c = SceneConfig(task="dumbbell")
    text = dump_config(c)
    assert "hinge_damping: -1.0\n" in text
    old = hashlib.sha256(f"SceneConfig\n{text.replace('hinge_damping: -1.0' + chr(10), '')}".encode()).hexdigest()[:16]
    assert config_hash(c) == old
    assert config_hash(SceneConfig(task="dumbbell", hinge_damping=1e-3)) != old


def test_dump_config_is_drakes_yaml_of_the_value_it_holds_now():
    # dump_config remembers texts by value: a config changed in place (a nested list, a
    # nested field) dumps as Drake's own yaml_dump_typed of its new value, and equal values
    # of different types are not confused.
    from pydrake.common.yaml import yaml_dump_typed

    from drake_tactile.config import SceneConfig, TrajectoryConfig, dump_config

    c = ExperimentConfig()
    first = dump_config(c)
    assert first == yaml_dump_typed(c)
    c.learning.direct_masses.append(0.5)
    c.control.kalman.m0 = 0.25
    assert dump_config(c) == yaml_dump_typed(c) != first
    assert "0.25" in dump_config(c)
    assert dump_config(SceneConfig(task="ball")) == yaml_dump_typed(SceneConfig(task="ball"))
    assert dump_config(TrajectoryConfig()) == yaml_dump_typed(TrajectoryConfig())
