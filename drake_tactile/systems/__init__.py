"""LeafSystems of drake_tactile, one per module."""
