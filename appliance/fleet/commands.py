"""`framewright fleet ...`: the fleet page, design offers, and the fleet's certificates and ACL."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add `fleet` (the page) and its office commands."""
    p = sub.add_parser("fleet", help="the fleet page over the MQTT broker, and office commands")
    p.add_argument("--config", type=Path, default=None,
                   help="fleet view YAML (default configs/fleet.yaml)")
    p.add_argument("--port", type=int, default=None, help="override the page's port (0 = free)")
    p.set_defaults(func=_view)
    cmds = p.add_subparsers(dest="fleet_command", metavar="FLEET_COMMAND")
    offer = cmds.add_parser("offer", help="offer a signed design bundle to cells")
    offer.add_argument("bundle", type=Path, help="a .fwb made by `framewright bundle create`")
    offer.add_argument("--cell", required=True, action="append", help="SITE/CELL (repeat)")
    offer.add_argument("--expires-h", type=float, default=168.0,
                       help="hours until the broker drops an offer no cell has answered")
    offer.add_argument("--config", type=Path, default=None, help="fleet view YAML")
    offer.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the broker")
    offer.set_defaults(func=_offer)
    ca = cmds.add_parser("ca", help="create the fleet's CA and its empty revocation list "
                         "(office side: ca.key never leaves the office)")
    ca.add_argument("--out", type=Path, required=True)
    ca.set_defaults(func=_ca)
    issue = cmds.add_parser("issue", help="a certificate signed by the fleet CA")
    issue.add_argument("--ca", type=Path, required=True, help="folder with ca.key and ca.crt")
    issue.add_argument("--out", type=Path, required=True)
    who = issue.add_mutually_exclusive_group(required=True)
    who.add_argument("--cell", help="SITE/CELL: a box's client certificate (box.crt)")
    who.add_argument("--office", action="store_true", help="the office's client certificates: "
                     "office.crt (the fleet page) and offer.crt (`fleet offer`)")
    who.add_argument("--broker", nargs="+", metavar="HOST", help="the broker's server certificate")
    issue.set_defaults(func=_issue)
    sign = cmds.add_parser("sign", help="sign a box's box.csr with the fleet CA (the subject is "
                           "set here: <site>.<cell>, never an office name)")
    sign.add_argument("csr", type=Path)
    sign.add_argument("--ca", type=Path, required=True, help="folder with ca.key and ca.crt")
    sign.add_argument("--cell", help="SITE/CELL the box is (the request must name the same)")
    sign.add_argument("--out", type=Path, required=True, help="the box.crt to write")
    sign.set_defaults(func=_sign)
    revoke = cmds.add_parser("revoke", help="put a certificate on the CA's revocation list")
    revoke.add_argument("cert", type=Path, help="the certificate (e.g. a lost box's box.crt)")
    revoke.add_argument("--ca", type=Path, required=True, help="folder with ca.key and ca.crt")
    revoke.add_argument("--out", type=Path, default=None,
                        help="also write the list here (the broker's crlfile)")
    revoke.set_defaults(func=_revoke)
    acl = cmds.add_parser("acl", help="the mosquitto ACL for a list of cells")
    acl.add_argument("--cell", action="append", required=True, help="SITE/CELL (repeat)")
    acl.add_argument("--out", type=Path, default=None, help="write here (default: stdout)")
    acl.set_defaults(func=_acl)


def _cell(text: str) -> tuple[str, str]:
    from appliance.fleet.errors import FleetInputError

    parts = text.split("/")
    if len(parts) != 2 or not all(parts):
        raise FleetInputError("--cell", f"{text!r} is not SITE/CELL")
    return parts[0], parts[1]


def _load(path: Path | None):  # type: ignore[no-untyped-def]
    from appliance.config import CONFIGS_DIR, validate_file
    from appliance.fleet.settings import FleetViewSettings

    path = path or CONFIGS_DIR / "fleet.yaml"
    settings = validate_file(FleetViewSettings, path)
    tls = settings.broker.tls
    base = path.resolve().parent
    for name in ("ca_file", "cert_file", "key_file"):
        value = getattr(tls, name)
        if not value.is_absolute():
            setattr(tls, name, base / value)
    return settings


def _view(args: argparse.Namespace) -> int:
    import logging

    from appliance.fleet.view import run_fleet_view

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    settings = _load(args.config)
    if args.port is not None:
        settings.port = args.port
    return run_fleet_view(settings, lambda text: print(text, flush=True))


def _offer(args: argparse.Namespace) -> int:
    from appliance.fleet.offer import offer_bundle

    cells = [_cell(c) for c in args.cell]
    topics = offer_bundle(_load(args.config), args.bundle, cells, args.timeout,
                          max(1, int(args.expires_h * 3600)))
    print(f"{args.bundle}: offered on {', '.join(topics)}")
    return 0


def _ca(args: argparse.Namespace) -> int:
    from appliance.fleet.certs import make_ca

    issued = make_ca(args.out)
    print(json.dumps({"key": str(issued.key), "cert": str(issued.cert)}))
    return 0


def _issue(args: argparse.Namespace) -> int:
    from appliance.fleet.broker import OFFER_USER, OFFICE_USER
    from appliance.fleet.certs import box_user, issue

    if args.cell:
        issued = issue(args.ca, box_user(*_cell(args.cell)), args.out, "box")
    elif args.office:
        issued = issue(args.ca, OFFICE_USER, args.out, "office")
        issue(args.ca, OFFER_USER, args.out, "offer")
    else:
        issued = issue(args.ca, args.broker[0], args.out, "broker", tuple(args.broker))
    print(json.dumps({"key": str(issued.key), "cert": str(issued.cert)}))
    return 0


def _sign(args: argparse.Namespace) -> int:
    from appliance.fleet.certs import sign_csr

    cell = _cell(args.cell) if args.cell else None
    print(f"{sign_csr(args.ca, args.csr, args.out, cell)}: signed (copy it and ca.crt to the box)")
    return 0


def _revoke(args: argparse.Namespace) -> int:
    from appliance.fleet.certs import revoke

    who, crl = revoke(args.ca, args.cert, args.out)
    print(f"{args.cert}: {who} revoked; {crl} lists it (copy it to the broker's crlfile; "
          "`systemctl reload mosquitto` refuses new connections, a restart also drops a "
          "connected one)")
    return 0


def _acl(args: argparse.Namespace) -> int:
    from appliance.fleet.broker import acl_text

    text = acl_text([_cell(c) for c in args.cell])
    if args.out is None:
        print(text)
    else:
        args.out.write_text(text + "\n")
    return 0
