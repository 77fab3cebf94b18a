# C4 against the dumbbell hinge's damping (experiments/sweep.py --task dumbbell --config
# experiments/studies/c4_damping.yaml --grid scene.hinge_damping=...; experiments/c4_study.py):
# the single-mass pathways and the oracle on the three test lines, one trial a cell; every
# cell records its own damping's PID data and trains its own maps.
strategies: [dynamics, tactile, fused, oracle]
trials: 1
