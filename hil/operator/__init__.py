"""Operator clients: ``auto`` (the SITL harness's simulated human); the web operator comes later."""
