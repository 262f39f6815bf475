"""Dask over TLS: a real LocalCluster that speaks only tls://, with a certificate
authority and a certificate made by the openssl command for the test. The campaign's
client takes its credentials from the scenario's [cluster] keys, or from Dask's config
(and so from DASK_DISTRIBUTED__COMM__TLS__... in the environment), and gets the serial
rows; missing or bad credentials are refused before anything is written, naming the key."""

import shutil
import subprocess

import pytest
from test_campaign import SCENARIO, _flight_rows

from testbed import scenario
from testbed.campaign import dask_security, run_campaign
from testbed.errors import InputError

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command for the test's certificates")
RUNS = 6
QUIET = dict(progress=lambda _line: None)
PLAIN = SCENARIO.replace("runs = 40", f"runs = {RUNS}")
CREDENTIALS = '\n[cluster]\ntls_ca_file = "pki/ca.pem"\ntls_cert_file = "pki/node.pem"\ntls_key_file = "pki/node.key"\n'


def _pki(folder):
    """A CA and one certificate it signs, for localhost and 127.0.0.1, server and client
    use, with their keys (EC P-256, two days)."""
    folder.mkdir()

    def openssl(*args):
        subprocess.run(["openssl", *args], cwd=folder, check=True, capture_output=True)

    curve = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")
    openssl("req", "-x509", *curve, "-keyout", "ca.key", "-out", "ca.pem", "-days", "2", "-subj", "/CN=glideback test CA",
            "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign")
    openssl("req", *curve, "-keyout", "node.key", "-out", "node.csr", "-subj", "/CN=localhost")
    (folder / "node.ext").write_text("basicConstraints = CA:FALSE\nkeyUsage = digitalSignature\n"
                                     "extendedKeyUsage = serverAuth, clientAuth\n"
                                     "subjectAltName = DNS:localhost, IP:127.0.0.1\n"
                                     "subjectKeyIdentifier = hash\nauthorityKeyIdentifier = keyid\n")
    openssl("x509", "-req", "-in", "node.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
            "-out", "node.pem", "-days", "2", "-extfile", "node.ext")
    return folder / "ca.pem", folder / "node.pem", folder / "node.key"


@pytest.fixture(scope="module")
def tls(tmp_path_factory):
    """(folder, CA, certificate, key, scheduler address of a TLS-only LocalCluster, serial rows)."""
    from distributed import LocalCluster
    from distributed.security import Security
    root = tmp_path_factory.mktemp("tls")
    ca, cert, key = _pki(root / "pki")
    (root / "plain.toml").write_text(PLAIN)
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("GLIDEBACK_CACHE", str(root / "cache"))
        run_campaign(root / "plain.toml", root / "serial", workers=1, report=False, **QUIET)
        security = Security(tls_ca_file=str(ca), tls_scheduler_cert=str(cert), tls_scheduler_key=str(key),
                            tls_worker_cert=str(cert), tls_worker_key=str(key), tls_client_cert=str(cert),
                            tls_client_key=str(key), require_encryption=True)
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, protocol="tls", host="127.0.0.1",
                          security=security, dashboard_address=None) as cluster:
            yield root, ca, cert, key, cluster.scheduler_address, _flight_rows(root / "serial")


def test_the_cluster_speaks_only_tls(tls):
    from distributed import Client
    address = tls[4]
    assert address.startswith("tls://")
    with pytest.raises((OSError, TimeoutError)):
        Client(address.replace("tls://", "tcp://"), timeout="3s")


def test_a_campaign_on_a_tls_cluster_with_the_scenarios_credentials(tls, monkeypatch):
    root, *_, address, rows = tls
    monkeypatch.setenv("GLIDEBACK_CACHE", str(root / "cache"))
    (root / "tls.toml").write_text(PLAIN + CREDENTIALS)  # the files of _pki(root / "pki")
    result = run_campaign(root / "tls.toml", root / "tls-scenario", scheduler=address, report=False, **QUIET)
    assert (result.stored, result.interrupted) == (RUNS, False)
    assert _flight_rows(root / "tls-scenario") == rows


def test_a_campaign_on_a_tls_cluster_with_dasks_config(tls, monkeypatch):
    import dask
    root, ca, cert, key, address, rows = tls
    monkeypatch.setenv("GLIDEBACK_CACHE", str(root / "cache"))
    config = {"distributed.comm.tls.ca-file": str(ca), "distributed.comm.tls.client.cert": str(cert),
              "distributed.comm.tls.client.key": str(key)}
    with dask.config.set(config):
        result = run_campaign(root / "plain.toml", root / "tls-config", scheduler=address, max_runs=3, report=False,
                              **QUIET)
    assert result.stored == 3 and _flight_rows(root / "tls-config") == rows[:3]


def test_credentials_from_the_environment(tls, monkeypatch):
    import dask
    root, ca, cert, key, *_ = tls
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TLS__CA_FILE", str(ca))
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT", str(cert))
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY", str(key))
    dask.config.refresh()
    try:
        security = dask_security("tls://127.0.0.1:1", scenario.load(root / "plain.toml"))
    finally:
        monkeypatch.undo()
        dask.config.refresh()
    assert (security.tls_ca_file, security.tls_client_cert, security.tls_client_key) == (str(ca), str(cert), str(key))
    assert security.require_encryption


def _refused(root, name, text, match, scheduler="tls://127.0.0.1:1"):
    """run_campaign of a scenario with `text` appended raises an InputError matching
    `match`, and writes nothing."""
    path = root / f"{name}.toml"
    path.write_text(PLAIN + text)
    with pytest.raises(InputError, match=match) as info:
        run_campaign(path, root / f"out-{name}", scheduler=scheduler, **QUIET)
    assert not (root / f"out-{name}").exists()
    return str(info.value)


def test_bad_credentials_are_refused_before_anything_is_written(tls, tmp_path):
    root, ca, cert, key, *_ = tls
    for f in (ca, cert, key):
        shutil.copy(f, tmp_path / f.name)
    (tmp_path / "junk.pem").write_text("not a certificate\n")
    subprocess.run(["openssl", "ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", "other.key"],
                   cwd=tmp_path, check=True, capture_output=True)
    message = _refused(tmp_path, "missing", '\n[cluster]\ntls_ca_file = "nowhere/ca.pem"\ntls_cert_file = "node.pem"\n',
                       r"\[cluster\] tls_ca_file: file .*nowhere/ca.pem' not found")
    assert "missing.toml" in message
    _refused(tmp_path, "no-ca", '\n[cluster]\ntls_cert_file = "node.pem"\n', r"\[cluster\] tls_ca_file: missing")
    _refused(tmp_path, "tcp", CREDENTIALS.replace("pki/", ""), r"\[cluster\] tls_ca_file, .*not a tls:// address",
             scheduler="tcp://127.0.0.1:1")
    _refused(tmp_path, "junk-ca", '\n[cluster]\ntls_ca_file = "junk.pem"\ntls_cert_file = "node.pem"\ntls_key_file = "node.key"\n',
             r"\[cluster\] tls_ca_file: .*junk.pem: not a PEM certificate")
    _refused(tmp_path, "wrong-key", '\n[cluster]\ntls_ca_file = "ca.pem"\ntls_cert_file = "node.pem"\ntls_key_file = "other.key"\n',
             r"\[cluster\] tls_cert_file and .*\[cluster\] tls_key_file: the client certificate does not load")
    message = _refused(tmp_path, "none", "", r"no TLS tls_ca_file or tls_cert_file for the client")
    assert "DASK_DISTRIBUTED__COMM__TLS__CA_FILE" in message and "distributed.comm.tls.client.cert" in message


def test_credentials_of_another_authority_are_refused_by_the_cluster(tls, tmp_path, monkeypatch):
    root, *_, address, _rows = tls
    monkeypatch.setenv("GLIDEBACK_CACHE", str(root / "cache"))
    _pki(tmp_path / "pki")
    message = _refused(tmp_path, "stranger", CREDENTIALS, r"cannot reach the Dask scheduler", scheduler=address)
    assert "TLS" in message
