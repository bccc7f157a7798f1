"""A campaign on a TLS-secured Dask cluster: certificates made here, servers on 127.0.0.1 only.

The test makes a certificate authority and certificates for the scheduler, a
worker and the campaign's client (``cryptography``), starts ``dask scheduler``
and ``dask worker`` with them on 127.0.0.1, runs a small campaign through the
CLI with ``--tls-ca-file/--tls-cert/--tls-key``, and shows that a client
without a certificate is refused and that the campaign stores nothing then.
Every process is bounded in time and killed at the end.
"""

from __future__ import annotations

import datetime
import ipaddress
import os
import signal
import socket
import ssl
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from odin_cosim.errors import InputError
from odin_cosim.verify.campaign.cluster import cluster_security, is_plain_remote

x509 = pytest.importorskip("cryptography.x509")
from cryptography.hazmat.primitives import hashes, serialization  # noqa: E402
from cryptography.hazmat.primitives.asymmetric import ec  # noqa: E402
from cryptography.x509.oid import NameOID  # noqa: E402

DASK = Path(sys.executable).with_name("dask")


def _name(common: str):
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common)])


def _write_key(key, path: Path) -> None:
    path.write_bytes(
        key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())
    )


def make_certificates(folder: Path) -> dict[str, Path]:
    """A CA and, signed by it, certificates for ``scheduler``, ``worker`` and ``client`` (PEM files)."""
    folder.mkdir(parents=True, exist_ok=True)
    now = datetime.datetime.now(datetime.timezone.utc)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca = (
        x509.CertificateBuilder()
        .subject_name(_name("odin-cosim test CA"))
        .issuer_name(_name("odin-cosim test CA"))
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(ca_key, hashes.SHA256())
    )
    files = {"ca": folder / "ca.pem"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    for who in ("scheduler", "worker", "client"):
        key = ec.generate_private_key(ec.SECP256R1())
        cert = (
            x509.CertificateBuilder()
            .subject_name(_name(f"odin-cosim test {who}"))
            .issuer_name(ca.subject)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5))
            .not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(
                x509.SubjectAlternativeName([x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]),
                critical=False,
            )
            .sign(ca_key, hashes.SHA256())
        )
        files[who] = folder / f"{who}.pem"
        files[who].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
        files[f"{who}-key"] = folder / f"{who}-key.pem"
        _write_key(key, files[f"{who}-key"])
    return files


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------------ the options, without a cluster
def test_tls_options_are_checked(tmp_path):
    certs = make_certificates(tmp_path)
    assert cluster_security("tcp://127.0.0.1:8786") is None
    with pytest.raises(InputError, match="--tls-key missing"):
        cluster_security("tls://127.0.0.1:8786", ca_file=certs["ca"], cert=certs["client"])
    with pytest.raises(InputError, match="need a tls:// scheduler address"):
        cluster_security("tcp://127.0.0.1:8786", ca_file=certs["ca"], cert=certs["client"], key=certs["client-key"])
    with pytest.raises(InputError, match="--tls-cert .*nope.pem: the file does not exist"):
        cluster_security("tls://127.0.0.1:8786", ca_file=certs["ca"], cert=tmp_path / "nope.pem", key=certs["client-key"])
    with pytest.raises(InputError, match="not a PEM certificate and its key"):
        cluster_security("tls://127.0.0.1:8786", ca_file=certs["ca"], cert=certs["client"], key=certs["worker-key"])
    with pytest.raises(InputError, match="needs --tls-ca-file, --tls-cert and --tls-key"):
        cluster_security("tls://127.0.0.1:8786")
    with pytest.raises(InputError, match="must start with tcp:// or tls://"):
        cluster_security("ws://127.0.0.1:8786")
    security = cluster_security("tls://127.0.0.1:8786", ca_file=certs["ca"], cert=certs["client"], key=certs["client-key"])
    assert security.require_encryption and security.tls_client_cert == str(certs["client"])
    assert is_plain_remote("tcp://10.0.0.5:8786") and not is_plain_remote("tcp://127.0.0.1:8786")
    assert not is_plain_remote("tls://10.0.0.5:8786")


def test_dask_tls_configuration_is_used(tmp_path):
    import dask

    certs = make_certificates(tmp_path)
    config = {
        "distributed.comm.tls.ca-file": str(certs["ca"]),
        "distributed.comm.tls.client.cert": str(certs["client"]),
        "distributed.comm.tls.client.key": str(certs["client-key"]),
    }
    with dask.config.set(config):
        security = cluster_security("tls://127.0.0.1:8786")
    assert security.tls_ca_file == str(certs["ca"]) and security.tls_client_key == str(certs["client-key"])


# ------------------------------------------------------------------ a real TLS cluster on 127.0.0.1
def _start(args, log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [str(DASK), *args],
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
        start_new_session=True,
        env={**os.environ, "DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES": "0"},
    )


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.fixture
def tls_cluster(tmp_path):
    """``dask scheduler`` and one ``dask worker`` with TLS on 127.0.0.1; yields (address, certificates)."""
    if not DASK.exists():
        pytest.skip(f"{DASK} is missing")
    certs = make_certificates(tmp_path)
    port = _free_port()
    address = f"tls://127.0.0.1:{port}"
    tls = ["--tls-ca-file", str(certs["ca"])]
    scheduler = _start(
        ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--protocol", "tls", "--no-dashboard", *tls,
         "--tls-cert", str(certs["scheduler"]), "--tls-key", str(certs["scheduler-key"])],
        tmp_path / "scheduler.log",
    )
    worker = None
    try:
        deadline = time.monotonic() + 60
        while address not in (tmp_path / "scheduler.log").read_text(errors="replace"):
            if scheduler.poll() is not None or time.monotonic() > deadline:
                pytest.fail("the TLS scheduler did not start:\n" + (tmp_path / "scheduler.log").read_text(errors="replace"))
            time.sleep(0.2)
        worker = _start(
            ["worker", address, "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard", *tls,
             "--tls-cert", str(certs["worker"]), "--tls-key", str(certs["worker-key"])],
            tmp_path / "worker.log",
        )
        yield address, certs
    finally:
        if worker is not None:
            _stop(worker)
        _stop(scheduler)


def _campaign_file(folder: Path) -> Path:
    path = folder / "tls.toml"
    path.write_text(
        'name = "tls-check"\nseed = 5\nruns = 2\n[fields]\nmax_obstacles = 2\nduration_s = 8.0\n'
        '[requirements]\nmin_clearance_m = 0.2\n[[configs]]\nname = "ours"\n',
        encoding="utf-8",
    )
    return path


def _rows(db: Path) -> int:
    if not db.exists():
        return 0
    with sqlite3.connect(db) as con:
        tables = {t for (t,) in con.execute("select name from sqlite_master where type='table'")}
        return con.execute("select count(*) from runs").fetchone()[0] if "runs" in tables else 0


def _cli(args, timeout_s: float = 300.0) -> subprocess.CompletedProcess:
    code = "import sys; from odin_cosim.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=timeout_s, check=False)


def test_campaign_runs_on_a_tls_cluster_and_a_client_without_certificate_is_refused(tls_cluster, tmp_path):
    from distributed import Client
    from distributed.security import Security

    address, certs = tls_cluster
    campaign = _campaign_file(tmp_path)

    # a TLS client that trusts the CA but presents no certificate: the scheduler ends the connection
    context = ssl.create_default_context(cafile=str(certs["ca"]))
    port = int(address.rsplit(":", 1)[1])
    with pytest.raises((ssl.SSLError, ConnectionError)):
        with socket.create_connection(("127.0.0.1", port), timeout=10) as raw:
            with context.wrap_socket(raw, server_hostname="127.0.0.1") as conn:
                conn.sendall(b"\0" * 8)
                if not conn.recv(1):
                    raise ConnectionError("closed by the scheduler")
    # a client whose certificate another authority signed: refused too
    rogue = make_certificates(tmp_path / "rogue")
    with pytest.raises((OSError, TimeoutError)):
        Client(address, security=Security(tls_ca_file=str(certs["ca"]), tls_client_cert=str(rogue["client"]),
                                          tls_client_key=str(rogue["client-key"]), require_encryption=True), timeout=5)
    # the campaign with a tls:// address but no certificate: refused before connecting, nothing stored
    bare = _cli(["campaign", str(campaign), "--scheduler", address, "--out", str(tmp_path / "bare"), "--no-progress"])
    assert bare.returncode == 2 and "needs --tls-ca-file" in bare.stderr, bare.stderr
    assert _rows(tmp_path / "bare" / "campaign.db") == 0
    # the campaign over plain TCP to the TLS port: refused, exit 2, nothing stored
    plain = _cli(["campaign", str(campaign), "--scheduler", address.replace("tls://", "tcp://"),
                  "--out", str(tmp_path / "plain"), "--no-progress"], timeout_s=120)
    assert plain.returncode == 2, plain.stderr
    assert "cannot connect" in plain.stderr
    assert _rows(tmp_path / "plain" / "campaign.db") == 0

    # with the client certificate: the runs are done on the TLS worker and stored
    done = _cli(["campaign", str(campaign), "--scheduler", address, "--tls-ca-file", str(certs["ca"]),
                 "--tls-cert", str(certs["client"]), "--tls-key", str(certs["client-key"]),
                 "--out", str(tmp_path / "tls"), "--no-progress"])
    assert done.returncode in (0, 1), done.stderr
    assert _rows(tmp_path / "tls" / "campaign.db") == 2
    assert "tls://127.0.0.1" in done.stdout + done.stderr
