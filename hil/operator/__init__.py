"""Operator clients: ``web`` (a person answering in a browser page: ``web``, ``site``, ``page`` and
``static/``) and ``auto`` (the SITL harness's simulated human)."""
