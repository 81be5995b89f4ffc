"""The experiment kinds' names, as a two-arm or N-arm scenario resolves them and as its
campaign's manifest and summary carry them (``kind``); import-free, so that the store reads
them without loading a robot."""

# The "kind" that a two-arm campaign's manifest scenario and summary carry.
TWO_ARM_KIND = "two_arms"
ARMS_KIND = "arms"  # N arms holding one object (harness.scenario.arms)
