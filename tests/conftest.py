"""Session-wide set-up: the scene cache lives in a temporary directory, never in the user's home.

Set at import, before any test runs, so that processes the tests spawn (vector env workers, the
scene prefetcher) inherit it.
"""
import os
import shutil
import tempfile

_CACHE = tempfile.mkdtemp(prefix="curiosity-test-cache-")
os.environ["CURIOSITY_CACHE"] = _CACHE


def pytest_unconfigure(config):
    shutil.rmtree(_CACHE, ignore_errors=True)
