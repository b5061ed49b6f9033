"""Hypothesis profiles of the workspace's property-based tests (test_fuzz_*.py).

``HYPOTHESIS_PROFILE`` selects one: ``ci`` (default, what `make test` runs: 20 cases per
target, so that the suite stays fast) or ``fuzz`` (what `make fuzz` runs: 10,000 cases per
target). No example database is written (runs are reproducible from the printed seed).
"""

import os
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

_COMMON = dict(deadline=None, database=None, print_blob=True,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.filter_too_much])
settings.register_profile('ci', max_examples=20, **_COMMON)
settings.register_profile('fuzz', max_examples=10_000, **_COMMON)
settings.load_profile(os.environ.get('HYPOTHESIS_PROFILE', 'ci'))
if os.environ.get('HYPOTHESIS_EXAMPLES'):  # e.g. a quick look between the two
    settings.register_profile('custom', settings(
        max_examples=int(os.environ['HYPOTHESIS_EXAMPLES'])))
    settings.load_profile('custom')

# The workspace tests import their shared graph pieces (graph_util.py, beside this file) by name;
# pytest runs with --import-mode=importlib, which does not put test folders on the path.
sys.path.insert(0, str(Path(__file__).resolve().parent))
