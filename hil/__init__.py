"""Human (and hardware) in the loop: the parts that run the mission.

``hil`` owns the asyncio flight daemon, the Zenoh link to the operator, the operator client (web
page and an automatic annotator), the SITL harness that joins the vehicle and the camera, the
demo, the daemon's configuration and the ``curiosity`` command line. It composes the other
packages and re-implements none of what they own.
"""
