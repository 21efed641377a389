"""The Zenoh link between the flight daemon, the camera and the operators (DESIGN.md §5).

- ``keys``: key expressions under ``curiosity/{vehicle}/`` and name validation;
- ``payloads`` (with ``fields`` and ``frame``): versioned payloads, validated field by field;
- ``views``: the SITL scene's disk views (an npz archive answered on ``sim/views``), validated likewise;
- ``session``: Zenoh peer sessions on explicit endpoints, multicast scouting off;
- ``operator_link``: the daemon's side: operator presence, annotation requests and replies.
"""
