"""Test-wide settings.

Hypothesis runs derandomized by default, so the suite (and CI) sees the same examples every
run: a failure is reproducible and never depends on the draw. ``HYPOTHESIS_PROFILE=explore``
draws fresh random examples on every run to hunt for new counterexamples (a random draw is how
``test_scaling_of_an_unresolvable_spread_is_the_identity`` was found); a failure found that
way becomes an explicit test.
"""

import os

from hypothesis import settings

settings.register_profile("default", derandomize=True, deadline=None)
settings.register_profile("explore", derandomize=False, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

if os.environ.get("PYTEST_XDIST_WORKER"):
    # Parallel workers already fill the cores: a multi-threaded BLAS in each would
    # oversubscribe them (vehid._threads), so every worker runs its BLAS on one thread.
    from vehid._threads import limit_process_blas

    limit_process_blas()
