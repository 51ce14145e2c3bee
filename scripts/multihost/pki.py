"""A throwaway certificate authority and one key and certificate per host (``openssl``), and
the Zenoh configurations that use them: mutual TLS on every link (docs/deployment.md).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

#: the Zenoh session lease [ms]: a partitioned peer is noticed within about this long
LEASE_MS = 2000


def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, text=True)


def make_ca(d: Path, name: str = "ca") -> tuple[Path, Path]:
    """(certificate, key) of a new self-signed CA in ``d``."""
    d.mkdir(parents=True, exist_ok=True)
    key, cert = d / f"{name}-key.pem", d / f"{name}.pem"
    _openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", key.name, cwd=d)
    _openssl(
        "req", "-x509", "-new", "-key", key.name, "-sha256", "-days", "2", "-subj",
        f"/CN=maglev demo {name}", "-out", cert.name, cwd=d,
    )  # fmt: skip
    key.chmod(0o600)
    return cert, key


def make_host_cert(d: Path, ca: tuple[Path, Path], host: str, ips: list[str]) -> tuple[Path, Path]:
    """(certificate, key) of ``host``, signed by ``ca``, valid for the IP addresses ``ips``."""
    key, csr, cert = d / f"{host}-key.pem", d / f"{host}.csr", d / f"{host}.pem"
    ext = d / f"{host}.ext"
    ext.write_text("subjectAltName = " + ", ".join(f"IP:{ip}" for ip in ips) + "\n")
    _openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", key.name, cwd=d)
    _openssl("req", "-new", "-key", key.name, "-subj", f"/CN={host}", "-out", csr.name, cwd=d)
    _openssl(
        "x509", "-req", "-in", csr.name, "-CA", str(ca[0]), "-CAkey", str(ca[1]),
        "-CAcreateserial", "-days", "2", "-sha256", "-extfile", ext.name, "-out", cert.name,
        cwd=d,
    )  # fmt: skip
    key.chmod(0o600)
    return cert, key


def tls_block(ca: Path, cert: Path | None, key: Path | None, listen: bool) -> dict:
    """``transport/link/tls`` of a router (``listen``) or a client; no ``cert``: a client that
    has only the CA (it cannot authenticate itself).
    """
    tls: dict = {"root_ca_certificate": str(ca), "enable_mtls": True}
    if cert is not None and key is not None:
        side = "listen" if listen else "connect"
        tls |= {f"{side}_private_key": str(key), f"{side}_certificate": str(cert)}
    if not listen:
        tls["verify_name_on_connect"] = True
    return tls


def write_config(path: Path, tls: dict | None) -> Path:
    """A Zenoh JSON5 (JSON) configuration: the lease, and ``tls`` if given.  Mode, endpoints and
    scouting are set by the maglev processes themselves.
    """
    link: dict = {"tx": {"lease": LEASE_MS, "keep_alive": 4}}
    if tls is not None:
        link["tls"] = tls
    path.write_text(json.dumps({"transport": {"link": link}}, indent=2))
    return path
