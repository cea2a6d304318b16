"""Suite-wide test settings.

Hypothesis runs derandomized: every run (a developer's, CI's) draws the same examples, so a property test
cannot pass on one machine and fail on the next by chance. New examples come from changing the tests, and
``--hypothesis-seed`` still explores by hand.
"""

from hypothesis import settings

settings.register_profile("fls3d", derandomize=True, deadline=None)
settings.load_profile("fls3d")
