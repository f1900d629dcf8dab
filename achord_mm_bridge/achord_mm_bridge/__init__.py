"""ACHORD MM bridge: carries Envelopes and Acks between robots over authenticated UDP."""
