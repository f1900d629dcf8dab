"""ACHORD behaviours: return to comms when the reliable backlog grows, and goal arbitration."""
