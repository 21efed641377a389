"""The operator link's certificates: one CA, a certificate for each vehicle and each operator.

``curiosity keys init DIR --vehicle sitl --operator alice`` lays out (private keys 0600)::

    DIR/ca.pem                         the CA certificate: every process needs it
    DIR/ca.key                         the CA's private key: only `keys init` needs it; keep it here
    DIR/{vehicle}/vehicle.pem, .key    the vehicle side: daemon, camera and SITL of that vehicle
    DIR/{vehicle}/operators/{name}.pem, .key   one operator of that vehicle

Every process is given the same ``--keys DIR`` and picks its files by vehicle and role
(:func:`identity_files`). The vehicle side lets in, besides itself, exactly the operators whose
certificate lies in ``DIR/{vehicle}/operators/`` (:func:`roster`): copy the vehicle the ``.pem``
files only, an operator's laptop ``ca.pem`` and its own pair; delete an operator's ``.pem`` on the
vehicle to lock it out. Several vehicles may share one DIR (one CA): each vehicle's operators are
then authenticated everywhere, but the access rules (:mod:`hil.link.acl`) give them nothing on
another vehicle.

Who a certificate speaks for is its common name, which the access rules match:
``{vehicle}/vehicle`` and ``{vehicle}/operator/{name}`` (names are key chunks, free of ``/``, so
no name can pass for another). Certificates are ECDSA P-256, valid for both TLS server and client
(every Zenoh peer listens and connects), with ``localhost``, 127.0.0.1, ::1 and any ``hosts``
given as subject alternative names: a peer checks the name it connects to against them.
"""
from __future__ import annotations

import datetime as dt
import ipaddress
import os
from dataclasses import dataclass, field
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from hil.link.keys import check_name

LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "::1")
"""Names every certificate answers to, so that the loopback demo and tests verify names too."""


class KeysError(ValueError):
    """A keys directory that is missing a file, or one that would be overwritten."""


def vehicle_cn(vehicle: str) -> str:
    return f"{check_name(vehicle, 'vehicle')}/vehicle"


def operator_cn(vehicle: str, name: str) -> str:
    return f"{check_name(vehicle, 'vehicle')}/operator/{check_name(name, 'operator name')}"


@dataclass(frozen=True)
class KeysPlan:
    """What ``curiosity keys init`` makes."""

    vehicle: str = "sitl"
    """The vehicle whose certificate (and operators) are made; keys under ``DIR/{vehicle}/``."""
    operators: tuple[str, ...] = ()
    """Operator names of that vehicle, one certificate each."""
    hosts: tuple[str, ...] = ()
    """Extra DNS names or IP addresses the vehicle is reached at (``tls/HOST:7447``), besides loopback."""
    days: int = 730
    """Validity of the vehicle and operator certificates (the CA's is ten years)."""
    force: bool = False
    """Replace the vehicle's and the named operators' certificates and keys if they exist (the CA
    only with ``new_ca`` too). Without it an existing vehicle pair is kept and an existing operator
    is an error, so running init again with a new ``--operator`` adds that operator."""
    new_ca: bool = False
    """Make a new CA even if ``DIR/ca.pem`` exists (every certificate it signed stops working)."""

    def __post_init__(self) -> None:
        check_name(self.vehicle, "vehicle")
        for name in self.operators:
            check_name(name, "operator name")
        if len(set(self.operators)) != len(self.operators):
            raise KeysError(f"operator names must differ, got {list(self.operators)}")
        if not 1 <= self.days <= 3650:
            raise KeysError(f"days must be in 1..3650, got {self.days}")


@dataclass
class KeysReport:
    """What :func:`init_keys` wrote (paths) and kept."""

    written: list[Path] = field(default_factory=list)
    kept: list[Path] = field(default_factory=list)


def identity_files(directory: Path, vehicle: str, operator: str | None = None) -> tuple[Path, Path]:
    """``(certificate, private key)`` of the vehicle side (``operator`` None) or of one operator."""
    base = Path(directory) / check_name(vehicle, "vehicle")
    if operator is None:
        return base / "vehicle.pem", base / "vehicle.key"
    check_name(operator, "operator name")
    return base / "operators" / f"{operator}.pem", base / "operators" / f"{operator}.key"


def roster(directory: Path, vehicle: str) -> tuple[str, ...]:
    """The operator names of ``vehicle`` whose certificate lies in ``DIR/{vehicle}/operators/``."""
    folder = Path(directory) / check_name(vehicle, "vehicle") / "operators"
    names = sorted(p.stem for p in folder.glob("*.pem")) if folder.is_dir() else []
    return tuple(check_name(n, f"operator certificate name in {folder}") for n in names)


def common_name(cert_path: Path) -> str:
    cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    return cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value


def init_keys(directory: Path, plan: KeysPlan, now: dt.datetime | None = None) -> KeysReport:
    """Make (or complete) a keys directory as :data:`plan` says; refuses to overwrite unless ``force``."""
    directory = Path(directory)
    now = now or dt.datetime.now(dt.timezone.utc)
    report = KeysReport()
    vehicle_pair = identity_files(directory, plan.vehicle)
    operator_pairs = [identity_files(directory, plan.vehicle, name) for name in plan.operators]
    existing = [p for pair in operator_pairs for p in pair if p.exists()]
    if existing and not plan.force:
        raise KeysError(f"{', '.join(map(str, existing))} exist already: pass --force to replace them "
                        "(old certificates stay valid until they expire), or pick other names")
    new_vehicle = plan.force or not all(p.exists() for p in vehicle_pair)
    if any(p.exists() for p in vehicle_pair) and new_vehicle and not plan.force:
        raise KeysError(f"only one of {vehicle_pair[0]} and {vehicle_pair[1]} exists: pass --force to make both anew")
    wanted = ([vehicle_pair] if new_vehicle else []) + operator_pairs
    if not new_vehicle:
        report.kept += list(vehicle_pair)
    ca_cert_path, ca_key_path = directory / "ca.pem", directory / "ca.key"
    if plan.new_ca or not ca_cert_path.exists():
        if ca_key_path.exists() and not (plan.new_ca and plan.force):
            raise KeysError(f"{ca_key_path} exists without {ca_cert_path}, or a new CA was asked for: "
                            "pass --new-ca --force to replace the CA (everything it signed stops working)")
        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca_cert = _ca_certificate(ca_key, now)
        _write(ca_key_path, _key_pem(ca_key), private=True)
        _write(ca_cert_path, ca_cert.public_bytes(serialization.Encoding.PEM))
        report.written += [ca_cert_path, ca_key_path]
    else:
        if not ca_key_path.exists():
            raise KeysError(f"{ca_cert_path} exists but {ca_key_path} does not: new certificates need the "
                            "CA's key (run keys init where the CA was made)")
        ca_key = serialization.load_pem_private_key(ca_key_path.read_bytes(), password=None)
        ca_cert = x509.load_pem_x509_certificate(ca_cert_path.read_bytes())
        report.kept += [ca_cert_path, ca_key_path]
    names = [vehicle_cn(plan.vehicle)] * new_vehicle + [operator_cn(plan.vehicle, n) for n in plan.operators]
    for (cert_path, key_path), cn in zip(wanted, names):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = _leaf_certificate(cn, key, ca_cert, ca_key, plan.hosts, plan.days, now)
        _write(key_path, _key_pem(key), private=True)
        _write(cert_path, cert.public_bytes(serialization.Encoding.PEM))
        report.written += [cert_path, key_path]
    readme = directory / "README.txt"
    if not readme.exists():
        _write(readme, (__doc__ or "").encode())
        report.written.append(readme)
    return report


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _write(path: Path, data: bytes, private: bool = False) -> None:
    """Write ``data`` to ``path`` (folders 0700), a private key 0600 from its creation on."""
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if private else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(tmp, 0o600 if private else 0o644)
    os.replace(tmp, path)


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "curiosity"),
                      x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _ca_certificate(key: ec.EllipticCurvePrivateKey, now: dt.datetime) -> x509.Certificate:
    name = _name("curiosity CA")
    public = key.public_key()
    return (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(public)
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=3650))
            .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                         content_commitment=False, key_encipherment=False,
                                         data_encipherment=False, key_agreement=False,
                                         encipher_only=False, decipher_only=False), critical=True)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
            .sign(key, hashes.SHA256()))


def _leaf_certificate(cn: str, key: ec.EllipticCurvePrivateKey, ca_cert: x509.Certificate,
                      ca_key: ec.EllipticCurvePrivateKey, hosts: tuple[str, ...], days: int,
                      now: dt.datetime) -> x509.Certificate:
    public = key.public_key()
    return (x509.CertificateBuilder().subject_name(_name(cn)).issuer_name(ca_cert.subject)
            .public_key(public).serial_number(x509.random_serial_number())
            .not_valid_before(now - dt.timedelta(minutes=5)).not_valid_after(now + dt.timedelta(days=days))
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False,
                                         content_commitment=False, key_encipherment=False,
                                         data_encipherment=False, key_agreement=False,
                                         encipher_only=False, decipher_only=False), critical=True)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH,
                                                  ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
            .add_extension(x509.SubjectAlternativeName([_san(h) for h in dict.fromkeys(LOOPBACK_HOSTS + hosts)]),
                           critical=False)
            .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
            .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
            .sign(ca_key, hashes.SHA256()))


def _san(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        if not host or any(c in host for c in "/ *:") or len(host) > 253:
            raise KeysError(f"host must be a DNS name or an IP address, got {host!r}") from None
        return x509.DNSName(host)
