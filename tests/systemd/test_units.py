"""The systemd units: systemd's own checker accepts each one as installed, the companion daemon's is
hardened to an exposure of at most 2.0, and installing writes units and config but never
overwrites a site's config."""
import re
import shutil
import subprocess
import tomllib
from pathlib import Path

import pytest

from hil.link.pki import KeysPlan, init_keys
from hil.mission.config import load_config
from hil.service import UNITS, install_units

ROOT = Path(__file__).resolve().parents[2]
ANALYZE = shutil.which("systemd-analyze")
needs_analyze = pytest.mark.skipif(ANALYZE is None, reason="systemd-analyze is not installed (CI installs systemd)")


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    root = tmp_path_factory.mktemp("root")
    return root, install_units(ROOT, root)


@needs_analyze
@pytest.mark.parametrize("name", UNITS)
def test_systemd_analyze_verify_accepts_each_unit(installed, name):
    root, _ = installed
    r = subprocess.run([ANALYZE, "verify", str(root / "etc/systemd/system" / name)], capture_output=True, text=True)
    assert r.returncode == 0 and r.stderr.strip() == "", r.stderr


@needs_analyze
@pytest.mark.parametrize("name, most", [("curiosity-companion.service", 2.0), ("curiosity-camera.service", 2.0),
                                        ("curiosity-sitl.service", 2.0), ("curiosity-operator.service", 2.0)])
def test_the_units_are_hardened(installed, name, most):
    root, _ = installed
    r = subprocess.run([ANALYZE, "security", "--offline=true", str(root / "etc/systemd/system" / name)],
                       capture_output=True, text=True)
    level = re.search(r"Overall exposure level for \S+: ([0-9.]+)", r.stdout)
    assert level, r.stdout[-500:] + r.stderr
    assert float(level.group(1)) <= most, r.stdout[-3000:]


def test_install_writes_units_with_this_prefix_and_keeps_a_sites_config(tmp_path):
    written = install_units(ROOT, tmp_path)
    assert {p.name for p in written} == set(UNITS) | {"daemon.toml"}
    companion = (tmp_path / "etc/systemd/system/curiosity-companion.service").read_text()
    assert f"ExecStart={ROOT}/.venv/bin/curiosity fly --config /etc/curiosity/daemon.toml" in companion
    assert "Type=notify" in companion and "WatchdogSec=" in companion and "/opt/curiosity" not in companion
    config = tmp_path / "etc/curiosity/daemon.toml"
    assert tomllib.loads(config.read_text())["zenoh"]["keys"] == "/etc/curiosity/keys"  # secure by default
    init_keys(tmp_path / "keys", KeysPlan(vehicle="sitl"))
    shipped = load_config(config, keys=str(tmp_path / "keys"))           # the shipped config is valid
    assert shipped.log_dir == "/var/lib/curiosity/missions" and shipped.security is not None
    for name in UNITS:  # every unit that opens a Zenoh session is given the keys
        unit = (tmp_path / "etc/systemd/system" / name).read_text()
        assert ("--keys /etc/curiosity/keys" in unit) == (name != "curiosity-companion.service"), name
        assert "tcp/" not in unit and "DynamicUser" not in unit, name
    config.write_text("# the site's own\n")
    again = install_units(ROOT, tmp_path)
    assert config.read_text() == "# the site's own\n" and config not in again
    with pytest.raises(ValueError, match="no .venv/bin/curiosity"):
        install_units(tmp_path, tmp_path)
