"""ACHORD simulation: run a multi-robot mission on one machine."""
