"""How a campaign reaches a Dask cluster: the scheduler address and its TLS security.

A scheduler reached over plain ``tcp://`` runs whatever any client that reaches
its port submits, and sends the results in the clear.  For a cluster on a shared
network, start the scheduler and the workers with TLS and certificates signed by
your own certificate authority (Dask's own options; see the README, section
Campaigns) and give the campaign the same CA and a client certificate::

    odin-cosim campaign my.toml --scheduler tls://10.0.0.5:8786 \\
        --tls-ca-file ca.pem --tls-cert client.pem --tls-key client-key.pem

Without the three options a ``tls://`` address takes Dask's own security
configuration (``distributed.comm.tls.ca-file``, ``distributed.comm.tls.client.cert``
and ``distributed.comm.tls.client.key``, e.g. from ``~/.config/dask/*.yaml`` or
``DASK_DISTRIBUTED__COMM__TLS__CA_FILE``); with neither, it is refused.  The
scheduler started with ``--tls-ca-file`` requires every client and worker to
present a certificate signed by that CA, so a client without one is refused.
"""

from __future__ import annotations

import ipaddress
import os
import ssl
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from odin_cosim.errors import InputError

__all__ = ["TLSFiles", "cluster_security", "is_plain_remote"]

_CONFIG_KEYS = {
    "ca_file": "distributed.comm.tls.ca-file",
    "cert": "distributed.comm.tls.client.cert",
    "key": "distributed.comm.tls.client.key",
}


@dataclass(frozen=True)
class TLSFiles:
    """The PEM files a client presents to a TLS-secured Dask scheduler."""

    ca_file: Path
    """The certificate authority that signed the scheduler's and the workers' certificates."""
    cert: Path
    """This client's certificate, signed by that authority."""
    key: Path
    """The private key of ``cert``."""


_FLAGS = {"ca_file": "--tls-ca-file", "cert": "--tls-cert", "key": "--tls-key"}


def _scheme(address: str) -> str:
    return address.split("://", 1)[0].lower() if "://" in address else "tcp"


def is_plain_remote(address: str) -> bool:
    """True when ``address`` is plain TCP to a host other than this machine's loopback."""
    if _scheme(address) != "tcp":
        return False
    host = urlsplit(address if "://" in address else f"tcp://{address}").hostname or ""
    if host == "localhost":
        return False
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:
        return True


def _from_config() -> dict:
    import dask

    return {name: dask.config.get(key, default=None) for name, key in _CONFIG_KEYS.items()}


def _check_files(files: dict, origin: dict) -> TLSFiles:
    for name, value in files.items():
        path = Path(os.fspath(value))
        if not path.is_file():
            raise InputError(f"{origin[name]} {value}: the file does not exist")
        if not os.access(path, os.R_OK):
            raise InputError(f"{origin[name]} {value}: the file cannot be read")
    tls = TLSFiles(Path(files["ca_file"]), Path(files["cert"]), Path(files["key"]))
    try:
        ssl.create_default_context(cafile=str(tls.ca_file))
    except (ssl.SSLError, OSError) as exc:
        raise InputError(f"{origin['ca_file']} {tls.ca_file}: not a PEM certificate authority ({exc})") from None
    try:
        ssl.SSLContext(ssl.PROTOCOL_TLS_CLIENT).load_cert_chain(str(tls.cert), str(tls.key))
    except (ssl.SSLError, OSError) as exc:
        raise InputError(
            f"{origin['cert']} {tls.cert} with {origin['key']} {tls.key}: not a PEM certificate and its key ({exc})"
        ) from None
    return tls


def cluster_security(scheduler: str, *, ca_file=None, cert=None, key=None):
    """The :class:`distributed.security.Security` for ``scheduler``, or None for plain TCP.

    Parameters
    ----------
    scheduler : str
        The scheduler's address, ``tcp://HOST:PORT`` or ``tls://HOST:PORT``.
    ca_file, cert, key : path-like, optional
        ``--tls-ca-file``, ``--tls-cert`` and ``--tls-key``: all three or none.

    Returns
    -------
    distributed.security.Security or None
        A security object that requires encryption and presents the client
        certificate; None for a ``tcp://`` address without TLS files.

    Raises
    ------
    InputError
        When only some of the three files are given, a file is missing or not
        PEM, TLS files are given for a ``tcp://`` address, or a ``tls://``
        address has neither the files nor Dask's TLS configuration (exit 2).
    """
    given = {"ca_file": ca_file, "cert": cert, "key": key}
    scheme = _scheme(scheduler)
    if scheme not in ("tcp", "tls"):
        raise InputError(f"--scheduler {scheduler}: the address must start with tcp:// or tls://")
    if any(v is not None for v in given.values()):
        missing = [_FLAGS[n] for n, v in given.items() if v is None]
        if missing:
            raise InputError(f"{', '.join(missing)} missing: TLS needs --tls-ca-file, --tls-cert and --tls-key together")
        if scheme != "tls":
            raise InputError(f"--scheduler {scheduler}: the TLS files need a tls:// scheduler address")
        tls = _check_files(given, _FLAGS)
    elif scheme == "tls":
        configured = _from_config()
        if any(v is None for v in configured.values()):
            raise InputError(
                f"--scheduler {scheduler}: a tls:// scheduler needs --tls-ca-file, --tls-cert and --tls-key "
                "(or Dask's distributed.comm.tls configuration)"
            )
        tls = _check_files(configured, {n: f"Dask's {k}" for n, k in _CONFIG_KEYS.items()})
    else:
        return None
    from distributed.security import Security

    return Security(
        tls_ca_file=str(tls.ca_file),
        tls_client_cert=str(tls.cert),
        tls_client_key=str(tls.key),
        require_encryption=True,
    )
