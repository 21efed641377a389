"""Sessions: peer mode, multicast scouting off, explicit endpoints, closed on exit."""
import json

import pytest

from hil.link.session import (
    MESH_ENDPOINT, check_endpoint, free_endpoint, make_config, open_listening_session, open_session,
)


def test_config_is_peer_mode_with_multicast_scouting_off():
    conf = make_config(listen=["tcp/127.0.0.1:7000"], connect=["tcp/127.0.0.1:7001"])
    assert json.loads(conf.get_json("mode")) == "peer"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7000"]
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7001"]
    assert json.loads(make_config(connect=["tcp/127.0.0.1:7001"]).get_json("listen/endpoints")) == [MESH_ENDPOINT]


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "tcp/127.0.0.1", "tcp/127.0.0.1:70000", "http/x:1",
                                      "tcp/a b:1", "", None])
def test_bad_endpoints_are_refused(endpoint):
    with pytest.raises(ValueError, match="endpoint"):
        check_endpoint(endpoint)


def test_sessions_close_on_exit_and_need_an_endpoint():
    with open_listening_session() as (listener, endpoint):
        assert endpoint.startswith("tcp/127.0.0.1:")
        with open_session(connect=[endpoint]) as peer:
            assert not peer.is_closed()
        assert peer.is_closed() and not listener.is_closed()
    assert listener.is_closed()
    with pytest.raises(ValueError, match="at least one"):
        with open_session():
            pass
