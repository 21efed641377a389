"""Zenoh key expressions of one vehicle (DESIGN.md §5), all under ``curiosity/{vehicle}/``.

| key expression                         | publisher            | payload (``hil.link.payloads``)  |
|----------------------------------------|----------------------|----------------------------------|
| ``curiosity/{vehicle}/camera/frame``   | camera (SITL/real)   | binary header + JPEG             |
| ``curiosity/{vehicle}/sim/truth``      | SITL camera only     | JSON: frame stamp, subject box   |
| ``curiosity/{vehicle}/sim/views``      | SITL camera only (a queryable) | npz: the scene's disk views and boxes (``hil.link.views``) |
| ``curiosity/{vehicle}/annotation/request`` | daemon           | JSON header + JPEG               |
| ``curiosity/{vehicle}/annotation/reply``   | operators        | JSON: request id, box or none    |
| ``curiosity/{vehicle}/status``         | daemon               | JSON: phase, step, AP, cell (``hil.link.status``) |
| ``curiosity/{vehicle}/operator/{name}``| operators            | liveliness token, no payload     |

Vehicle and operator names are single key chunks: 1 to 64 characters of ``A-Z a-z 0-9 _ - .``,
starting with a letter or digit. That keeps them free of Zenoh's special characters
(``/ * $ ? #``) and of the empty chunk, so a name can never widen a subscription.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "curiosity"
DEFAULT_VEHICLE = "sitl"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")


class KeyNameError(ValueError):
    """A vehicle or operator name that is not one Zenoh-safe key chunk."""


def check_name(name: object, what: str = "name") -> str:
    """Return ``name`` if it is a valid key chunk, else raise :class:`KeyNameError` naming ``what``."""
    if not isinstance(name, str) or _NAME.fullmatch(name) is None:
        raise KeyNameError(
            f"{what} must be 1-64 characters of A-Z a-z 0-9 _ - . starting with a letter or digit, "
            f"got {name!r}")
    return name


@dataclass(frozen=True)
class VehicleKeys:
    """The key expressions of one vehicle; ``VehicleKeys("sitl").annotation_request`` etc."""

    vehicle: str = DEFAULT_VEHICLE

    def __post_init__(self) -> None:
        check_name(self.vehicle, "vehicle")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.vehicle}"

    @property
    def camera_frame(self) -> str:
        return f"{self.prefix}/camera/frame"

    @property
    def sim_truth(self) -> str:
        return f"{self.prefix}/sim/truth"

    @property
    def sim_views(self) -> str:
        """Queried, not published: the SITL camera answers with the scene's disk views."""
        return f"{self.prefix}/sim/views"

    @property
    def annotation_request(self) -> str:
        return f"{self.prefix}/annotation/request"

    @property
    def annotation_reply(self) -> str:
        return f"{self.prefix}/annotation/reply"

    @property
    def status(self) -> str:
        return f"{self.prefix}/status"

    @property
    def operators(self) -> str:
        """Every operator's liveliness token (a wildcard over one chunk)."""
        return f"{self.prefix}/operator/*"

    def operator(self, name: str) -> str:
        """The liveliness token of operator ``name``."""
        return f"{self.prefix}/operator/{check_name(name, 'operator name')}"

    def operator_name(self, key_expr: object) -> str:
        """The operator name in a token key of this vehicle; :class:`KeyNameError` for any other key."""
        key = str(key_expr)
        head = f"{self.prefix}/operator/"
        if not key.startswith(head):
            raise KeyNameError(f"{key!r} is not an operator token of vehicle {self.vehicle!r}")
        return check_name(key[len(head):], "operator name")
