"""
What every ACHORD node shares, in one small package.

The data classes and their QoS profiles, parameter declaration and validation, the entry
point, health rules, the team key, payload codecs and the test helpers. It depends on no
other ACHORD package, so a behaviour, NCDS or bridge change never depends on the Data Reporter.
"""
