"""ACHORD Data Reporter: reliable per-topic queues between robots, and the data classes."""
