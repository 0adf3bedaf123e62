"""`framewright bundle keygen|create|verify`: the office signs field updates, anyone checks them."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import TYPE_CHECKING

from appliance.errors import BadInputError

if TYPE_CHECKING:
    from appliance.updates.slots import Slots

DESIGN_SUFFIXES = (".dxf", ".btlx", ".ifc", ".json")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the `bundle` sub-commands."""
    p = sub.add_parser("bundle", help="signed field-update bundles (.fwb)")
    bsub = p.add_subparsers(dest="bundle_command", metavar="ACTION", required=True)
    k = bsub.add_parser("keygen", help="write OUT/office.key (mode 600) and OUT/office.pub")
    k.add_argument("--out", type=Path, required=True)
    k.set_defaults(func=_keygen)
    c = bsub.add_parser("create", help="pack and sign a design, site configuration or package")
    c.add_argument("--key", type=Path, required=True, help="the office's signing key")
    c.add_argument("--design", type=Path, help="DXF, BTLx, IFC or components.json")
    c.add_argument("--config", type=Path, help="a site configuration (YAML)")
    c.add_argument("--package", type=Path, help="an appliance package (.deb)")
    c.add_argument("--version", required=True, help="N or dotted numbers; must grow")
    target = c.add_mutually_exclusive_group(required=True)
    target.add_argument("--site", help="the site (site_name) it is for")
    target.add_argument("--fleet", help="or every box of this fleet")
    c.add_argument("--note", default="", help="a line shown to the crew")
    c.add_argument("--out", type=Path, required=True)
    c.set_defaults(func=_create)
    v = bsub.add_parser("verify", help="check a bundle: exit 0 and the manifest, or 2 and why")
    v.add_argument("bundle", type=Path)
    v.add_argument("--pub", type=Path, required=True, help="a public key or a keys folder")
    v.add_argument("--site", help="refuse a bundle made for another site")
    v.add_argument("--fleet", help="the fleet this box belongs to")
    v.set_defaults(func=_verify)
    register_update(sub)


def register_update(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add `framewright update`: software slots on the box (systemd calls boot and rollback)."""
    p = sub.add_parser("update", help="software releases in slots: status, boot, rollback")
    usub = p.add_subparsers(dest="update_command", metavar="ACTION", required=True)
    for name, helptext, func in (
            ("status", "the releases, the one in force and the one on trial", _status),
            ("boot", "ExecStartPre=: count a start of a release on trial, roll back when it "
             "has used its starts or passed its deadline", _boot),
            ("rollback", "OnFailure=: go back to the last good release", _rollback),
            ("healthy", "count one healthy cycle of the release on trial", _healthy)):
        a = usub.add_parser(name, help=helptext)
        a.add_argument("--prefix", type=Path, default=Path("/opt/framewright"))
        a.add_argument("--max-boots", type=int, default=3)
        a.add_argument("--deadline-s", type=float, default=300.0)
        a.add_argument("--good-after", type=int, default=20)
        a.add_argument("--reason", default="asked for on the command line")
        a.set_defaults(func=func)
    a = usub.add_parser("adopt", help="the postinst: make the packaged release current unless "
                        "a newer good release is current")
    a.add_argument("version")
    a.add_argument("--prefix", type=Path, default=Path("/opt/framewright"))
    a.set_defaults(func=_adopt, max_boots=3, deadline_s=300.0, good_after=20)


def _slots(args: argparse.Namespace) -> Slots:
    from appliance.updates.slots import Slots

    return Slots(args.prefix, args.max_boots, args.deadline_s, args.good_after)


def _print_state(slots: Slots) -> None:
    from dataclasses import asdict

    state = asdict(slots.state())
    state.update(current=slots.current(), releases=slots.versions())
    print(json.dumps(state))


def _status(args: argparse.Namespace) -> int:
    _print_state(_slots(args))
    return 0


def _boot(args: argparse.Namespace) -> int:
    slots = _slots(args)
    reason = slots.boot()
    if reason:
        print(f"rolled back to {slots.current()}: {reason}")
    return 0


def _rollback(args: argparse.Namespace) -> int:
    slots = _slots(args)
    target = slots.rollback(args.reason)
    print(f"rolled back to {target}" if target else "nothing to roll back to")
    return 0


def _adopt(args: argparse.Namespace) -> int:
    print(f"current release: {_slots(args).adopt_package(args.version)}")
    return 0


def _healthy(args: argparse.Namespace) -> int:
    slots = _slots(args)
    if slots.healthy_cycle():
        print(f"release {slots.current()} marked good")
    return 0


def _keygen(args: argparse.Namespace) -> int:
    from appliance.updates.keys import keygen

    key, pub, kid = keygen(args.out)
    print(f"signing key {key} (keep it in the office), public key {pub}, key id {kid}")
    return 0


def _payload(path: Path, role: str) -> tuple[str, str, bytes]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise BadInputError(path, f"cannot read: {exc.strerror or exc}") from None
    name = re.sub(r"[^A-Za-z0-9._-]", "_", path.name).lstrip("._-")[:120] or role
    return name, role, data


def _create(args: argparse.Namespace) -> int:
    from appliance.updates.bundle import VERSION_RE, Target, pack
    from appliance.updates.keys import load_private

    if not re.match(VERSION_RE, args.version):
        raise BadInputError("--version", f"{args.version!r} is not N or dotted numbers")
    if args.package is not None and (args.design or args.config):
        raise BadInputError(args.package, "a package bundle carries nothing else")
    files = []
    if args.design is not None:
        if args.design.suffix.lower() not in DESIGN_SUFFIXES:
            raise BadInputError(args.design, f"a design is one of {', '.join(DESIGN_SUFFIXES)}")
        files.append(_payload(args.design, "design"))
    if args.config is not None:
        files.append(_payload(args.config, "config"))
    if args.package is not None:
        if args.package.suffix != ".deb":
            raise BadInputError(args.package, "a package is a .deb")
        files.append(_payload(args.package, "package"))
    if not files:
        raise BadInputError("bundle create", "give --design, --config or --package")
    kind = "package" if args.package else "design" if args.design else "config"
    key = load_private(args.key)
    data = pack(key, kind, args.version, Target(site=args.site, fleet=args.fleet),  # type: ignore[arg-type]
                files, note=args.note)  # type: ignore[arg-type]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".part")
    tmp.write_bytes(data)
    tmp.replace(args.out)
    print(f"{args.out}: {kind} version {args.version}, {len(data)} bytes")
    return 0


def _verify(args: argparse.Namespace) -> int:
    from appliance.updates.bundle import verify
    from appliance.updates.keys import TrustStore

    trust = TrustStore.load(args.pub)
    verified = verify(args.bundle, trust, site=args.site, fleet=args.fleet)
    out = verified.manifest.model_dump(mode="json", exclude_none=True)
    out["bundle_sha256"] = verified.sha256
    print(json.dumps(out, indent=1))
    return 0
