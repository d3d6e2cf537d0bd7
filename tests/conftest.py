"""Test-session settings.

Hypothesis explores new random examples on every local run (that is how it finds the
rare cases); under CI (``CI`` set, as ``.ci/run`` runs) it is derandomized, so a CI
verdict depends on the commit alone and a failure reproduces with the same command.
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
