"""ACHORD Data Reporter: reliable per-topic queues between robots, with end-to-end ACKs."""
