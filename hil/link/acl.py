"""Zenoh access control for one vehicle's link: default deny, subjects by certificate common name.

Every vehicle-side session (daemon, camera, SITL) enforces these rules on what its peers send it
(ingress) and what it sends them (egress); the subjects are the TLS certificates' common names
(:mod:`hil.link.pki`):

| subject | may | on |
|---|---|---|
| ``{vehicle}/vehicle`` (daemon, camera, SITL) | everything, both ways | ``curiosity/{vehicle}/**`` |
| ``{vehicle}/operator/{name}`` | publish (put in, see the subscriber out) | ``annotation/reply`` |
| | declare its own liveliness token | ``operator/{name}`` only |
| | subscribe (declare in, get puts out) | ``annotation/request``, ``camera/frame``, ``status``, ``sim/truth`` (SITL: the auto operator answers from it) |
| | see the daemon's presence subscriber | ``operator/*`` |
| anyone else (another vehicle's operator, another vehicle) | nothing | |

Zenoh needs both halves of each exchange allowed: a reply reaches the daemon only if the daemon may
send its subscriber declaration out (egress ``declare_subscriber``) and receive the put (ingress
``put``); a frame reaches an operator only if the operator's subscriber may come in and the put go
out (checked in tests/hil/link/test_security.py, each half removed in turn during development). A
rule's key must cover the whole key expression a peer declares: Zenoh does not match a
subscription to a superset of a rule's key, so the presence rule names ``operator/*`` itself.

The rules cannot see payloads: an operator may still put a reply naming another operator. The
daemon's link keeps the first valid reply per request whoever it names; a reply's name is a label,
the certificate is the authority.
"""
from __future__ import annotations

from hil.link.keys import VehicleKeys, check_name
from hil.link.pki import operator_cn, vehicle_cn

ALL_MESSAGES = ("put", "delete", "query", "reply", "declare_subscriber", "declare_queryable",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query")


def _rule(rule_id: str, messages: list[str], flow: str, keys: list[str]) -> dict:
    return {"id": rule_id, "messages": messages, "flows": [flow], "permission": "allow", "key_exprs": keys}


def vehicle_acl(vehicle: str, operators: tuple[str, ...]) -> dict:
    """The ``access_control`` section for the vehicle side of ``vehicle`` with these operators."""
    keys = VehicleKeys(vehicle)
    reads = [keys.annotation_request, keys.camera_frame, keys.status, keys.sim_truth]
    rules = [
        _rule("vehicle-in", list(ALL_MESSAGES), "ingress", [f"{keys.prefix}/**"]),
        _rule("vehicle-out", list(ALL_MESSAGES), "egress", [f"{keys.prefix}/**"]),
        _rule("op-reply-in", ["put"], "ingress", [keys.annotation_reply]),
        _rule("op-reply-out", ["declare_subscriber"], "egress", [keys.annotation_reply]),
        _rule("op-read-in", ["declare_subscriber"], "ingress", reads),
        _rule("op-read-out", ["put"], "egress", reads),
        _rule("op-presence-out", ["declare_liveliness_subscriber"], "egress", [keys.operators]),
    ]
    subjects = [{"id": "vehicle", "cert_common_names": [vehicle_cn(vehicle)]}]
    policies = [{"rules": ["vehicle-in", "vehicle-out"], "subjects": ["vehicle"]}]
    if operators:
        subjects.append({"id": "operators", "cert_common_names": [operator_cn(vehicle, n) for n in operators]})
        policies.append({"rules": ["op-reply-in", "op-reply-out", "op-read-in", "op-read-out", "op-presence-out"],
                         "subjects": ["operators"]})
    for name in operators:  # each operator's token is its own: one rule and subject per operator
        check_name(name, "operator name")
        rules.append(_rule(f"token-{name}", ["liveliness_token"], "ingress", [keys.operator(name)]))
        subjects.append({"id": f"operator-{name}", "cert_common_names": [operator_cn(vehicle, name)]})
        policies.append({"rules": [f"token-{name}"], "subjects": [f"operator-{name}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}
