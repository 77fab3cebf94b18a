"""drake_tactile package."""
