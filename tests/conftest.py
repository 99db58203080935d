"""Shared test settings.

Hypothesis runs a bounded number of examples with no deadline: these machines
are shared and noisy, and no test here asserts on time.
"""

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", max_examples=2000, deadline=None)
settings.load_profile("ci")
