"""`framewright bundle keygen|create|verify`: the office signs field updates (one key per role,
key lists signed by the root key), anyone checks them."""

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
DEFAULT_LIFE_DAYS = 30  # appliance.updates.bundle.DEFAULT_LIFE_DAYS (not imported: fast --help)
ROLE_CHOICES = ("root", "design", "config", "software", "model")


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add the `bundle` sub-commands."""
    p = sub.add_parser("bundle", help="signed field-update bundles (.fwb)")
    bsub = p.add_subparsers(dest="bundle_command", metavar="ACTION", required=True)
    k = bsub.add_parser("keygen", help="write OUT/office.key (mode 600) and OUT/office.pub")
    k.add_argument("--out", type=Path, required=True)
    k.add_argument("--name", default="office", help="file names NAME.key and NAME.pub (e.g. "
                   "root, software): one key per role, the root key kept offline")
    k.set_defaults(func=_keygen)
    c = bsub.add_parser("create", help="pack and sign a design, site configuration or package")
    c.add_argument("--key", type=Path, required=True, help="the office's signing key")
    c.add_argument("--design", type=Path, help="DXF, BTLx, IFC or components.json")
    c.add_argument("--config", type=Path, help="a site configuration (YAML)")
    c.add_argument("--package", type=Path, help="an appliance package (.deb)")
    c.add_argument("--model", type=Path, action="append", default=[], help="a model .gguf; "
                   "again for its vision projector .gguf (a model bundle, signed by a model key)")
    c.add_argument("--keys", action="store_true", help="a key list (signed by a root key): "
                   "--add-key ROLE:PUB and --revoke ID")
    c.add_argument("--add-key", action="append", default=[], metavar="ROLE:PUB",
                   help="with --keys: trust this public key for ROLE (root: key rotation)")
    c.add_argument("--revoke", action="append", default=[], metavar="KEY_ID",
                   help="with --keys: refuse bundles of this key id from now on")
    c.add_argument("--version", required=True, help="N or dotted numbers; must grow")
    target = c.add_mutually_exclusive_group(required=True)
    target.add_argument("--site", help="the site (site_name) it is for")
    target.add_argument("--fleet", help="or every box of this fleet")
    c.add_argument("--device", help="and only the box provisioned with this device id")
    c.add_argument("--expires", help="YYYY-MM-DD or an ISO 8601 time (UTC); default "
                   f"{DEFAULT_LIFE_DAYS} days from now")
    c.add_argument("--role", choices=ROLE_CHOICES, help="the role of the signing key "
                   "(default: the payload's: design, config, software for a .deb, root for --keys)")
    c.add_argument("--note", default="", help="a line shown to the crew")
    c.add_argument("--out", type=Path, required=True)
    c.set_defaults(func=_create)
    v = bsub.add_parser("verify", help="check a bundle: exit 0 and the manifest, or 2 and why")
    v.add_argument("bundle", type=Path)
    v.add_argument("--pub", type=Path, required=True, help="a public key or a keys folder")
    v.add_argument("--site", help="refuse a bundle made for another site")
    v.add_argument("--fleet", help="the fleet this box belongs to")
    v.add_argument("--device", help="this box's device id (a bundle for another is refused)")
    v.set_defaults(func=_verify)
    register_update(sub)


def register_update(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add `framewright update`: software slots on the box (systemd calls boot and rollback)."""
    p = sub.add_parser("update", help="software releases in slots (root's): status, boot, "
                       "rollback, apply")
    usub = p.add_subparsers(dest="update_command", metavar="ACTION", required=True)
    for name, helptext, func in (
            ("status", "the releases, the one in force and the one on trial", _status),
            ("boot", "ExecStartPre=+: count a start of a release on trial, roll back when it "
             "has used its starts or passed its deadline", _boot),
            ("rollback", "OnFailure=: go back to the last good release", _rollback),
            ("apply", "framewright-updater.service (root): carry out the service's requests "
             "in its spool (re-verified bundles, switch, good, rollback)", _apply)):
        a = usub.add_parser(name, help=helptext)
        a.add_argument("--prefix", type=Path, default=Path("/opt/framewright"))
        a.add_argument("--max-boots", type=int, default=3)
        a.add_argument("--deadline-s", type=float, default=300.0)
        a.add_argument("--good-after", type=int, default=20)
        a.add_argument("--reason", default="asked for on the command line")
        a.add_argument("--spool", type=Path, default=Path("/var/lib/framewright/spool"))
        a.add_argument("--config", type=Path, default=Path("/etc/framewright/site.yaml"),
                       help="the site configuration (site, fleet, keys) bundles are checked on")
        a.add_argument("--restart", default="framewright.service",
                       help="the unit restarted after a switch or rollback ('' for none)")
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


def _apply(args: argparse.Namespace) -> int:
    import subprocess

    from appliance.config import load_config
    from appliance.updates.keysets import load_trust
    from appliance.updates.spool import Box, apply, root_keysets

    config, _ = load_config(args.config)
    settings = config.service.updates
    try:
        device = settings.device_id_file.read_text(encoding="utf-8").strip() or None
    except OSError:
        device = None
    slots = _slots(args)
    keysets = root_keysets(slots)  # root's own copies, never the service's
    box = Box(lambda: load_trust(settings.keys_dir, keysets), config.site_name,
              settings.fleet, device)

    def restart(version: str) -> None:
        if args.restart:
            subprocess.run(["systemctl", "restart", "--no-block", args.restart], check=False)

    for line in apply(args.spool, slots, box, restart):
        print(line)
    return 0


def _keygen(args: argparse.Namespace) -> int:
    from appliance.updates.keys import keygen

    key, pub, kid = keygen(args.out, args.name)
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
    import datetime

    from appliance.updates.bundle import KIND_ROLE, VERSION_RE, Target, iso, pack, parse_time
    from appliance.updates.keys import load_private

    if not re.match(VERSION_RE, args.version):
        raise BadInputError("--version", f"{args.version!r} is not N or dotted numbers")
    if args.package is not None and (args.design or args.config or args.keys):
        raise BadInputError(args.package, "a package bundle carries nothing else")
    files = []
    if args.keys:
        if args.design or args.config:
            raise BadInputError("--keys", "a key list bundle carries nothing else")
        files.append(_key_list(args.add_key, args.revoke))
    elif args.add_key or args.revoke:
        raise BadInputError("--add-key", "--add-key and --revoke go with --keys")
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
    if args.model and (files or len(args.model) > 2):
        raise BadInputError("--model", "a model bundle carries a model and at most its "
                                       "projector, nothing else")
    for path in args.model:
        if path.suffix != ".gguf":
            raise BadInputError(path, "a model is a .gguf file")
        files.append(_payload(path, "model"))
    if not files:
        raise BadInputError("bundle create", "give --design, --config, --package, --model "
                                             "or --keys")
    kind = ("keys" if args.keys else "package" if args.package else "model" if args.model else
            "design" if args.design else "config")
    if args.role is not None and args.role != KIND_ROLE[kind]:
        raise BadInputError("--role", f"a {kind} bundle is signed by a {KIND_ROLE[kind]} key, "
                                      f"not {args.role}")
    now = datetime.datetime.now(datetime.timezone.utc)
    try:
        expires = parse_time(args.expires) if args.expires else \
            now + datetime.timedelta(days=DEFAULT_LIFE_DAYS)
    except ValueError as exc:
        raise BadInputError("--expires", str(exc)) from None
    if expires <= now:
        raise BadInputError("--expires", f"{iso(expires)} is not in the future")
    key = load_private(args.key)
    try:
        target = Target(site=args.site, fleet=args.fleet, device=args.device)
    except ValueError as exc:
        raise BadInputError("--device", str(exc).splitlines()[-1]) from None
    data = pack(key, kind, args.version, target, files, note=args.note,  # type: ignore[arg-type]
                expires=iso(expires))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".part")
    tmp.write_bytes(data)
    tmp.replace(args.out)
    print(f"{args.out}: {kind} version {args.version}, signed as {KIND_ROLE[kind]}, expires "
          f"{iso(expires)}, {len(data)} bytes")
    return 0


def _key_list(add: list[str], revoke: list[str]) -> tuple[str, str, bytes]:
    from appliance.updates.errors import BundleRefused
    from appliance.updates.keysets import KEYS_FILE, key_list_bytes

    pairs = []
    for item in add:
        role, _, pub = item.partition(":")
        if role not in ROLE_CHOICES or not pub:
            raise BadInputError("--add-key", f"{item!r} is not ROLE:PUB (roles: "
                                             f"{', '.join(ROLE_CHOICES)})")
        pairs.append((role, Path(pub)))
    try:
        return KEYS_FILE, "keys", key_list_bytes(pairs, revoke)
    except BundleRefused as exc:
        raise BadInputError(exc.source, exc.detail) from None


def _verify(args: argparse.Namespace) -> int:
    from appliance.updates.bundle import verify
    from appliance.updates.keys import TrustStore

    trust = TrustStore.load(args.pub)
    verified = verify(args.bundle, trust, site=args.site, fleet=args.fleet, device=args.device)
    out = verified.manifest.model_dump(mode="json", exclude_none=True)
    out["bundle_sha256"] = verified.sha256
    print(json.dumps(out, indent=1))
    return 0
