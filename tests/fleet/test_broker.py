"""The shipped broker drop-in on Debian's mosquitto, and identities that cannot be borrowed:
the certificate's name is the client id, the office signs only box names, revoked
certificates are refused on the broker."""

from __future__ import annotations

from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.x509.oid import NameOID

from appliance.cli import main
from appliance.errors import BadInputError
from appliance.fleet.board import Board
from appliance.fleet.certs import new_key, revoke, sign_csr, write_key
from appliance.fleet.errors import BrokerUnreachableError
from appliance.fleet.link import MqttLink
from tests.fleet.broker import DEBIAN_CONF, DROP_IN, Broker
from tests.fleet.test_link import wait_for


def _keys(text: str) -> set[str]:
    return {ln.split()[0] for ln in text.splitlines() if ln.strip() and not ln.startswith("#")}


def test_the_drop_in_repeats_nothing_debians_main_config_sets() -> None:
    shipped, main_keys = _keys(DROP_IN.read_text()), _keys(DEBIAN_CONF.read_text())
    assert not shipped & main_keys, f"duplicate keys: {shipped & main_keys}"
    for key in ("use_username_as_clientid", "max_queued_messages", "max_queued_bytes",
                "message_size_limit", "crlfile", "require_certificate", "acl_file"):
        assert key in shipped


def test_a_cell_and_the_page_connect_through_debians_config_and_the_drop_in(
        broker: Broker) -> None:
    """The module's broker is Debian's main file plus the shipped drop-in (tests/fleet/broker.py)."""
    assert "include_dir" in broker.conf.read_text()
    assert (broker.conf.parent / "conf.d" / "framewright.conf").is_file()
    board = Board()
    page = MqttLink(broker.settings("office"), "ignored", ("framewright/+/+/#",), board.on_message)
    cell = MqttLink(broker.settings("siteA.cell1"), "ignored")
    for link in (page, cell):
        link.start()
        link.wait_connected(10)
    try:
        acked: list[int] = []
        doc = b'{"schema": "framewright.fleet/1", "kind": "metrics", "data": {"n": 1}}'
        cell.publish("framewright/siteA/cell1/metrics", doc, on_ack=lambda: acked.append(1))
        wait_for(lambda: ("siteA", "cell1") in board.cells and acked, 10, "the message")
    finally:
        cell.stop()
        page.stop()
    assert "Error" not in broker.output()


def _victim_survives(victim: MqttLink, topic: str) -> bool:
    acked: list[int] = []
    victim.publish(topic, b"{}", on_ack=lambda: acked.append(1))
    wait_for(lambda: bool(acked), 10, "the victim's publish")
    return victim.connected.is_set() and victim.connects == 1


@pytest.mark.parametrize("borrowed", ["siteA.cell2", "framewright-siteA-cell2", "office"])
def test_a_certificate_cannot_connect_as_another_client(broker: Broker, borrowed: str) -> None:
    """With use_username_as_clientid the id a client asks for is replaced by its certificate's
    name: cell1 asking for cell2's (or the page's) id kicks nobody off."""
    victim = MqttLink(broker.settings("siteA.cell2"), "framewright-siteA-cell2")
    victim.start()
    victim.wait_connected(10)
    thief = MqttLink(broker.settings("siteA.cell1"), borrowed)
    try:
        thief.start()
        thief.wait_connected(10)
        assert _victim_survives(victim, "framewright/siteA/cell2/metrics")
        assert thief.connected.is_set()
    finally:
        thief.stop()
        victim.stop()


def _csr(tmp: Path, cn: str, org: str | None = None) -> Path:
    key = new_key()
    write_key(key, tmp / f"{cn}.key")
    attrs = [x509.NameAttribute(NameOID.COMMON_NAME, cn)]
    if org:
        attrs.insert(0, x509.NameAttribute(NameOID.ORGANIZATION_NAME, org))
    csr = x509.CertificateSigningRequestBuilder().subject_name(x509.Name(attrs)).sign(
        key, hashes.SHA256())
    path = tmp / f"{cn}.csr"
    path.write_bytes(csr.public_bytes(serialization.Encoding.PEM))
    return path


@pytest.mark.parametrize("cn", ["office", "office-offer", "localhost", "siteA.cell1.x", ""])
def test_the_office_never_signs_a_request_for_a_name_that_is_not_a_box(
        broker: Broker, tmp_path: Path, cn: str, capsys: pytest.CaptureFixture[str]) -> None:
    csr = _csr(tmp_path, cn or "nameless")
    if not cn:  # a request without a common name
        key = new_key()
        csr.write_bytes(x509.CertificateSigningRequestBuilder().subject_name(x509.Name([]))
                        .sign(key, hashes.SHA256()).public_bytes(serialization.Encoding.PEM))
    with pytest.raises(BadInputError, match="not a box"):
        sign_csr(broker.ca, csr, tmp_path / "out.crt")
    assert main(["fleet", "sign", str(csr), "--ca", str(broker.ca), "--out",
                 str(tmp_path / "out.crt")]) == 2
    assert "is not a box's <site>.<cell>" in capsys.readouterr().err
    assert not (tmp_path / "out.crt").exists()


def test_a_request_for_another_cell_than_the_office_names_is_refused(
        broker: Broker, tmp_path: Path) -> None:
    csr = _csr(tmp_path, "siteA.cell2")
    with pytest.raises(BadInputError, match="asks for 'siteA.cell2', not 'siteA.cell1'"):
        sign_csr(broker.ca, csr, tmp_path / "out.crt", ("siteA", "cell1"))


def test_a_signed_request_gets_the_offices_subject_and_the_box_its_own_topics(
        broker: Broker, tmp_path: Path) -> None:
    """Only the public key comes from the request: the subject is the office's."""
    csr = _csr(tmp_path, "siteA.cell1", org="Evil Office")
    out = sign_csr(broker.ca, csr, tmp_path / "box.crt", ("siteA", "cell1"))
    cert = x509.load_pem_x509_certificate(out.read_bytes())
    assert cert.subject.rfc4514_string() == "CN=siteA.cell1,O=Framewright fleet"
    settings = broker.settings("siteA.cell1")
    settings.tls.cert_file, settings.tls.key_file = out, tmp_path / "siteA.cell1.key"
    link = MqttLink(settings, "x")
    link.start()
    try:
        link.wait_connected(10)
        acked: list[str] = []
        link.publish("framewright/siteA/cell2/metrics", b"{}", on_ack=lambda: acked.append("no"))
        link.publish("framewright/siteA/cell1/metrics", b"{}", on_ack=lambda: acked.append("own"))
        wait_for(lambda: "own" in acked, 10, "the own publish")
        wait_for(lambda: link.pending() == 0, 10, "both answers")
        assert acked == ["own"] and link.refused == 1
    finally:
        link.stop()


def test_a_revoked_certificate_is_refused_by_the_broker(tmp_path: Path) -> None:
    """`fleet revoke` writes the broker's crlfile; after a reload (SIGHUP) the broker refuses
    the revoked box and still takes the others."""
    b = Broker(tmp_path, [("siteA", "cell1"), ("siteA", "cell2")])
    b.start()
    links: list[MqttLink] = []

    def connect(who: str, timeout_s: float = 10) -> MqttLink:
        links.append(MqttLink(b.settings(who), "x"))
        links[-1].start()
        links[-1].wait_connected(timeout_s)
        return links[-1]
    try:
        connect("siteA.cell1").stop()
        assert main(["fleet", "revoke", str(b.cell_dir("siteA", "cell1") / "box.crt"),
                     "--ca", str(b.ca), "--out", str(b.fleet / "crl.pem")]) == 0
        b.reload()
        with pytest.raises(BrokerUnreachableError):
            connect("siteA.cell1", 3)
        assert not links[-1].connects
        connect("siteA.cell2")
        wait_for(lambda: "revoked" in b.output(), 10, "the broker's log line")
        _who, crl = revoke(b.ca, b.cell_dir("siteA", "cell2") / "box.crt")
        assert crl == b.ca / "crl.pem"  # the list grows: cell1 is still on it
        assert len(x509.load_pem_x509_crl(crl.read_bytes())) == 2
    finally:
        for link in links:
            link.stop()
        b.stop()
