"""ACHORD robot bring-up: one robot's nodes in one process."""
