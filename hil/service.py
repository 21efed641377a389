"""Installing the systemd units (``curiosity service install``): units, a default config, the commands.

The units in ``systemd/`` name the project's root as ``/opt/curiosity``; :func:`install_units`
writes them under ``root`` (``/`` for real; a temporary folder in tests) with that prefix replaced
by where this checkout lives, and puts the commented default ``daemon.toml`` in
``/etc/curiosity/`` unless one is there already (a site's config is never overwritten). Creating
the service user and enabling the units are left to the printed commands, so that nothing here
changes the system behind the operator's back.
"""
from __future__ import annotations

from pathlib import Path

UNITS = ("curiosity-companion.service", "curiosity-camera.service", "curiosity-sitl.service",
         "curiosity-operator.service")
PLACEHOLDER = "/opt/curiosity"
SOURCE = Path(__file__).resolve().parent.parent / "systemd"


def render_unit(name: str, prefix: str | Path) -> str:
    """The unit ``name`` with the project root ``prefix`` in place of ``/opt/curiosity``."""
    if name not in UNITS:
        raise ValueError(f"unknown unit {name!r}: one of {', '.join(UNITS)}")
    prefix = Path(prefix).resolve()
    if not (prefix / ".venv" / "bin" / "curiosity").exists():
        raise ValueError(f"{prefix} has no .venv/bin/curiosity: run `make install` there first")
    return (SOURCE / name).read_text().replace(PLACEHOLDER, str(prefix))


def install_units(prefix: str | Path, root: str | Path = "/") -> list[Path]:
    """Write the units and (if absent) the default config under ``root``; the paths written."""
    root = Path(root)
    written = []
    unit_dir = root / "etc" / "systemd" / "system"
    unit_dir.mkdir(parents=True, exist_ok=True)
    for name in UNITS:
        path = unit_dir / name
        path.write_text(render_unit(name, prefix))
        written.append(path)
    config = root / "etc" / "curiosity" / "daemon.toml"
    if not config.exists():
        config.parent.mkdir(parents=True, exist_ok=True)
        config.write_text((SOURCE / "daemon.toml").read_text())
        written.append(config)
    return written


NEXT_STEPS = """next, as root:
  useradd --system --home-dir /var/lib/curiosity --groups dialout,video curiosity
  curiosity keys init /etc/curiosity/keys --vehicle sitl --operator auto   # TLS keys the units use (add --host, --operator)
  chown -R curiosity: /etc/curiosity/keys                  # private keys 0600, readable by the service user only
  systemctl daemon-reload
  systemctl enable --now curiosity-companion.service      # the companion computer
  systemctl enable --now curiosity-camera.service         # its camera (a real one; SITL has its own)
  systemctl enable --now curiosity-sitl.service           # a SITL host (instead of a real autopilot)
  systemctl enable --now curiosity-operator.service       # an operator's box (the automatic operator)
  systemctl status curiosity-companion.service            # READY, then one STATUS line per step"""
