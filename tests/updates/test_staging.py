"""Staging: a good design bundle becomes pending, then active only after an accept, then good;
refusals change nothing in force; rollback brings the previous design back."""

from __future__ import annotations

import json

import pytest

from appliance.config import AppConfig
from appliance.design.model import Design
from appliance.updates.errors import BundleRefused
from appliance.updates.ledger import Ledger
from appliance.updates.settings import UpdateSettings
from appliance.updates.staging import Updates
from tests.fixtures.reference_frame import provisional_design
from tests.updates.conftest import SITE


def _design_bytes(frame_id: str = "W2", drop_last: int = 0) -> bytes:
    data = provisional_design().model_dump(mode="json")
    data["frame_id"] = frame_id
    if drop_last:
        data["components"] = data["components"][:-drop_last]
        ids = {c["component_id"] for c in data["components"]}
        for c in data["components"]:
            for key in ("prerequisites", "connected_to"):
                c["topology"][key] = [r for r in c["topology"][key] if r in ids]
    return json.dumps(data).encode()


class Box:
    """An Updates manager with a switch that records what went into force."""

    def __init__(self, tmp_path, office, **settings) -> None:
        self.events: list[tuple[str, str, str]] = []
        self.attention: dict[str, str] = {}
        self.in_force: list[Design] = []
        team = AppConfig().team
        self.updates = Updates(UpdateSettings(keys_dir=office.keys_dir, good_after_cycles=3,
                                              **settings),
                               Ledger(tmp_path / "fw.db"), site=SITE, team=team,
                               event=lambda kind, sev, msg, data=None: self.events.append(
                                   (kind, sev, msg)),
                               attention=self._attention)
        self.updates.switch = self._switch

    def _attention(self, key: str, message: str | None) -> None:
        if message is None:
            self.attention.pop(key, None)
        else:
            self.attention[key] = message

    def _switch(self, design: Design, source: str) -> int:
        self.in_force.append(design)
        return len(self.in_force)


def test_design_bundle_pending_then_active_after_accept_then_good(tmp_path, office):
    box = Box(tmp_path, office)
    staged = box.updates.receive(office.sign(_design_bytes("W2"), "5"), "usb:w2.fwb")
    assert staged.entry.status == "pending" and box.in_force == []
    assert "update-pending" in box.attention
    assert box.updates.safe_point(idle=True) is None  # no accept, no auto: nothing happens
    box.updates.accept(staged.entry.id, "session:phone")
    active = box.updates.safe_point(idle=False)
    assert active is not None and active.status == "active"
    assert active.accepted_by == "session:phone" and box.in_force[-1].frame_id == "W2"
    for _ in range(3):
        box.updates.after_cycle(healthy=True)
    assert box.updates.ledger.get(active.id).good_at is not None
    assert "update-pending" not in box.attention


def test_refusals_change_nothing_and_are_listed(tmp_path, office):
    box = Box(tmp_path, office)
    box.updates.accept(box.updates.receive(office.sign(_design_bytes(), "5"), "usb:a").entry.id,
                       "pin")
    box.updates.safe_point(idle=False)
    for bad in (office.sign(_design_bytes(), "4"), office.sign(_design_bytes(), "6", site="b"),
                office.sign(b"{not json", "7"), office.sign(_design_bytes()[:-40], "8")):
        with pytest.raises(BundleRefused):
            box.updates.receive(bad, "usb:bad")
    assert len(box.in_force) == 1 and box.updates.ledger.active().version == "5"
    refused = box.updates.ledger.by_status("refused", None)
    assert len(refused) == 4 and "update-refused" in box.attention
    assert [e for e in box.events if e[1] == "attention"]


def test_same_bundle_again_is_known_not_refused(tmp_path, office):
    box = Box(tmp_path, office)
    bundle = office.sign(_design_bytes(), "5")
    first = box.updates.receive(bundle, "usb:a")
    again = box.updates.receive(bundle, "usb:a")
    assert again.again and again.entry.id == first.entry.id


def test_auto_activation_waits_for_no_job_in_progress(tmp_path, office):
    box = Box(tmp_path, office, auto_activate=True)
    box.updates.receive(office.sign(_design_bytes(), "5"), "mqtt:fleet")
    assert box.updates.safe_point(idle=False) is None
    assert box.updates.safe_point(idle=True).accepted_by.startswith("auto")


def test_rollback_restores_the_previous_design(tmp_path, office):
    box = Box(tmp_path, office)
    box.updates.adopt(1, provisional_design(), "config")
    box.in_force.append(provisional_design())
    new = box.updates.receive(office.sign(_design_bytes("W3", drop_last=2), "9"), "usb:w3")
    box.updates.accept(new.entry.id, "pin")
    box.updates.safe_point(idle=False)
    assert box.in_force[-1].frame_id == "W3"
    box.updates.rollback("token")
    back = box.updates.safe_point(idle=False)
    assert box.in_force[-1].frame_id == provisional_design().frame_id
    assert back.accepted_by == "token (rollback)"
    assert box.updates.ledger.get(new.entry.id).status == "inactive"


def test_import_limits_refuse_a_huge_or_slow_design(tmp_path, office):
    from appliance.updates.settings import ImportLimits
    from appliance.updates.worker import import_limited

    limits = ImportLimits(max_entities=10)
    with pytest.raises(BundleRefused, match="entities, at most 10"):
        import_limited(_design_bytes(), ".json", "w.json", limits)
    with pytest.raises(BundleRefused, match="longer than"):
        import_limited(_design_bytes(), ".json", "w.json", ImportLimits(timeout_s=0.001))
    with pytest.raises(BundleRefused, match="components, at most 5"):
        import_limited(_design_bytes(), ".json", "w.json", ImportLimits(max_components=5))


def test_site_configuration_in_a_design_bundle_is_not_applied_and_says_so(tmp_path, office):
    from appliance.updates.bundle import Target, pack
    from appliance.updates.keys import load_private

    box = Box(tmp_path, office)
    bundle = pack(load_private(office.key_path), "design", "5", Target(site=SITE),
                  [("w.json", "design", _design_bytes()), ("site.yaml", "config", b"a: 1\n")])
    assert box.updates.receive(bundle, "usb:w").entry.status == "pending"
    assert any("site configuration in it is not applied" in e[2] for e in box.events)
