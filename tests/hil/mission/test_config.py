"""hil.mission.config: TOML in, a checked DaemonConfig out; every bad value names its key."""
import pytest

from hil.mission.config import ConfigError, DaemonConfig, load_config


def write(tmp_path, text):
    p = tmp_path / "daemon.toml"
    p.write_text(text)
    return p


def test_defaults_and_a_full_file(tmp_path):
    assert load_config(None) == DaemonConfig()
    cfg = load_config(write(tmp_path, """
[vehicle]
name = "drone-7"
url = "udpin://0.0.0.0:14541"
origin = [47.39, 8.54, 488.0]
[mission]
policy = "random"
platform = "B"
seconds = 60
end_on_win = false
request_deadline_s = 3.5
[zenoh]
listen = []
connect = ["tcp/127.0.0.1:7500"]
[log]
dir = "logs-here"
"""))
    assert (cfg.vehicle, cfg.platform, cfg.seconds, cfg.end_on_win, cfg.origin) == ("drone-7", "B", 60, False,
                                                                                      (47.39, 8.54, 488.0))
    assert cfg.listen == () and cfg.connect == ("tcp/127.0.0.1:7500",)
    assert cfg.s_a_mps == 10.0 and cfg.pad_rounds
    assert DaemonConfig(platform="native").s_a_mps == 2.5 and not DaemonConfig(platform="native").pad_rounds


def test_overrides_win_over_the_file(tmp_path):
    cfg = load_config(write(tmp_path, "[mission]\nplatform = 'B'\n"), platform="A", seconds=None)
    assert cfg.platform == "A" and cfg.seconds == 300.0


@pytest.mark.parametrize("text, key", [
    ("[mission]\nplatfrom = 'A'\n", "mission.platfrom"),
    ("[mision]\nplatform = 'A'\n", "mision"),
    ("[mission]\nplatform = 'C'\n", "mission.platform"),
    ("[mission]\nseconds = -5\n", "mission.seconds"),
    ("[mission]\nseconds = nan\n", "mission.seconds"),
    ("[mission]\nseconds = 'long'\n", "mission.seconds"),
    ("[mission]\nend_on_win = 1\n", "mission.end_on_win"),
    ("[mission]\npolicy = 'no/such/agent.pt'\n", "mission.policy"),
    ("[vehicle]\nname = 'a/b'\n", "vehicle.name"),
    ("[vehicle]\nurl = 'localhost'\n", "vehicle.url"),
    ("[vehicle]\norigin = [95.0, 8.0, 400.0]\n", "vehicle.origin"),
    ("[vehicle]\norigin = [1.0, 2.0]\n", "vehicle.origin"),
    ("[zenoh]\nlisten = ['127.0.0.1:7447']\n", "zenoh.listen"),
    ("[zenoh]\nlisten = 'tcp/127.0.0.1:7447'\n", "zenoh.listen"),
    ("mission = 3\n", "mission"),
    ("[mission\n", "not valid TOML"),
])
def test_a_bad_value_names_its_key(tmp_path, text, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(write(tmp_path, text))


def test_a_missing_file_and_an_existing_log_are_refused(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "nope.toml")
    (tmp_path / "old.mcap").write_bytes(b"x")
    with pytest.raises(ConfigError, match="log.path"):
        load_config(None, log_path=str(tmp_path / "old.mcap"))


def test_zenoh_keys_make_the_link_secure_and_missing_keys_stop_the_daemon_before_it_connects(tmp_path):
    from hil.link.pki import KeysPlan, init_keys

    keys = tmp_path / "keys"
    init_keys(keys, KeysPlan(vehicle="drone-7", operators=("alice",)))
    cfg = load_config(write(tmp_path, f'[vehicle]\nname = "drone-7"\n[zenoh]\nkeys = "{keys}"\n'))
    assert cfg.security.dir == keys and cfg.security.vehicle == "drone-7" and cfg.security.operator is None
    assert load_config(None).security is None
    with pytest.raises(ConfigError, match=r"zenoh\.keys.*vehicle\.pem is missing"):
        load_config(None, keys=str(keys))  # vehicle sitl has no certificate there
    with pytest.raises(ConfigError, match=r"zenoh\.keys.*tls/"):
        load_config(None, vehicle="drone-7", keys=str(keys), listen=("udp/127.0.0.1:7447",))
