#!/usr/bin/env bash
# `make image-test`: the .deb in a clean Debian bookworm root, installed with no network.
#
# 1. debootstrap --variant=minbase bookworm (Debian's mirror only);
# 2. the package's Debian dependencies from that mirror (apt), then the package itself with
#    dpkg in a network namespace of its own (unshare -n): the postinst builds the venv from
#    the bundled wheels, so PyPI cannot be reached even by accident;
# 3a. current -> releases/<version>; --version through /usr/bin/framewright and ExecStart=;
# 3. in the root: framewright --version, run --validate-config on /etc/framewright/site.yaml,
#    a short simulated run, provision; systemd-analyze verify on every unit;
# 4. the ownership scan: nothing under /opt/framewright, /usr or /etc that the service user
#    can write (run as that user: find -writable), also after root's updater has carried out
#    the service's requests (switch, good) and after the upgrade;
# 5. systemd-analyze security --offline=true exposure of every shipped unit (fails above 2.5);
# 6. upgrade: version N+1 (the same package relabelled) over N: the admin's site.yaml kept
#    with no prompt (stdin is /dev/null), a disabled service stays disabled and is not
#    restarted, an enabled one is restarted (systemctl is a logging stand-in: no PID 1 here);
# 7. remove (releases and current go, state and configuration stay), then purge (all gone).
set -euo pipefail
cd "$(dirname "$0")/.."
export PATH=$PATH:/usr/sbin:/sbin
ARCH=$(dpkg --print-architecture)
DEB=$(ls -t dist/framewright_*_"$ARCH".deb | head -1)
VERSION=$(dpkg-deb -f "$DEB" Version)
WORK=${IMAGE_TEST_DIR:-build/image-test}
ROOT=$WORK/root
MIRROR=${DEBIAN_MIRROR:-http://deb.debian.org/debian}
MAX_EXPOSURE=2.5
step() { echo "image-test: $*"; }
cleanup() {
  for m in proc dev; do if mountpoint -q "$ROOT/$m"; then umount -l "$ROOT/$m"; fi; done
  if findmnt -rn -o TARGET | grep -q "^$(realpath -m "$ROOT")/"; then
    echo "image-test: something is still mounted under $ROOT; not deleting it" >&2
  elif [ -z "${KEEP:-}" ]; then
    rm -rf "$ROOT"
  fi
}
trap cleanup EXIT
KEEP='' cleanup  # a root left by an earlier run
[ ! -e "$ROOT" ] || { echo "image-test: cannot clear $ROOT" >&2; exit 1; }
mkdir -p "$ROOT"
start=$(date +%s)
step "debootstrap bookworm ($MIRROR)"
debootstrap --variant=minbase bookworm "$ROOT" "$MIRROR" > "$WORK/debootstrap.log" 2>&1 \
  || { tail -20 "$WORK/debootstrap.log"; exit 1; }
mount -t proc proc "$ROOT/proc"; mount --bind /dev "$ROOT/dev"  # /dev/null, /dev/urandom
cp /etc/resolv.conf "$ROOT/etc/resolv.conf"
in_root() { chroot "$ROOT" env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 "$@"; }
deps=$(dpkg-deb -f "$DEB" Depends | tr ',' '\n' | sed -e 's/(.*)//' -e 's/ //g' | sort -u | tr '\n' ' ')
step "Debian dependencies: $deps"
in_root apt-get update -qq
in_root env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $deps \
  > "$WORK/apt.log" 2>&1 || { tail -20 "$WORK/apt.log"; exit 1; }
cp "$DEB" "$ROOT/tmp/framewright.deb"
step "dpkg -i $(basename "$DEB") with no network"
unshare -n chroot "$ROOT" env -i PATH=/usr/sbin:/usr/bin:/sbin:/bin HOME=/root LANG=C.UTF-8 \
  dpkg -i /tmp/framewright.deb
step "checks in the root"
# the release in force: current -> releases/<version>, run through /usr/bin and ExecStart=
[ "$(in_root readlink /opt/framewright/current)" = "releases/$VERSION" ] \
  || { echo "current: $(in_root readlink /opt/framewright/current), want releases/$VERSION"; exit 1; }
in_root test -f "/opt/framewright/releases/$VERSION/venv/.complete"
exec_start=$(sed -n 's/^ExecStart=\([^ ]*\).*/\1/p' "$ROOT/lib/systemd/system/framewright.service")
[ "$exec_start" = /opt/framewright/current/venv/bin/framewright ] \
  || { echo "ExecStart= runs $exec_start, not the current release"; exit 1; }
[ "$(in_root readlink /usr/bin/framewright)" = "$exec_start" ]
for cmd in /usr/bin/framewright "$exec_start" framewright; do
  got=$(in_root "$cmd" --version)
  [ "$got" = "framewright $VERSION" ] || { echo "$cmd --version: got '$got', want $VERSION"; exit 1; }
done
echo "  $got (/usr/bin/framewright and ExecStart= through current -> releases/$VERSION)"
in_root /opt/framewright/venv/bin/framewright update status --prefix /opt/framewright | sed 's/^/  /'
in_root framewright run --config /etc/framewright/site.yaml --validate-config
in_root test -s /etc/framewright/credentials/crew-pin -a -s /etc/framewright/credentials/site-token
[ "$(in_root stat -c %a /etc/framewright/credentials/crew-pin)" = 600 ]
in_root id framewright
in_root test -L /opt/framewright/venv -a -d /var/lib/framewright -a -d /media/framewright
# nothing at run time reads a checkout: the packaged demo configuration, run as the service user
in_root setpriv --reuid=framewright --regid=framewright --init-groups \
  env HOME=/var/lib/framewright STATE_DIRECTORY=/var/lib/framewright \
  framewright run --max-cycles 4 --port 0 --quiet --loop-hz 20 > "$WORK/run.log" 2>&1 \
  || { cat "$WORK/run.log"; exit 1; }
grep -E "^(status page|stopped after)" "$WORK/run.log" | sed 's/^/  /'
grep -q "stopped after cycle 4" "$WORK/run.log"
in_root framewright provision --hostname box --camera sim | sed 's/^/  /'
step "systemd-analyze verify"
for unit in "$ROOT"/lib/systemd/system/framewright*.{service,path,timer}; do
  name=$(basename "$unit")
  out=$(systemd-analyze verify --root="$ROOT" "/lib/systemd/system/$name" 2>&1 \
        | grep -v -e "^$" -e "Cannot add dependency job" || true)
  if [ -n "$out" ]; then echo "$out"; echo "verify $name: not clean"; exit 1; fi
  echo "  $name: clean"
done
as_service() { in_root setpriv --reuid=framewright --regid=framewright --init-groups \
  env HOME=/var/lib/framewright STATE_DIRECTORY=/var/lib/framewright "$@"; }
ownership_scan() {  # $1: when
  local found
  found=$(as_service find /opt/framewright /usr /etc -xdev ! -type l -writable 2>/dev/null \
          | head -20 || true)
  if [ -n "$found" ]; then echo "$found"; echo "ownership scan ($1): the service user can write the above"; exit 1; fi
  echo "  ownership scan ($1): nothing under /opt/framewright, /usr, /etc writable by framewright"
}
ownership_scan "after install"
step "root's updater, with no capabilities as its unit runs it, carries out the service's requests"
# as framewright-updater.service runs it: uid 0, an empty capability set, group framewright
updater() {
  in_root setpriv --groups "$(in_root id -g framewright)" --bounding-set -all --inh-caps -all \
    framewright update apply --restart '' | sed 's/^/  /'
}
spool() {  # $1: python statement on `s`, a Spool of the service's; run as the service user
  as_service /opt/framewright/venv/bin/python -c "import sys; from pathlib import Path
from appliance.updates.spool import Spool; s = Spool(Path('/var/lib/framewright/spool')); $1" \
    "${@:2}"
}
# a signed software bundle (a tiny release, no venv), re-verified and unpacked by root
in_root framewright bundle keygen --out /root/office --name software > /dev/null
in_root framewright provision --trust-key software:/root/office/software.pub | grep "trusted update key" | sed 's/^/  /'
TINY="$VERSION.9"
mkdir -p "$ROOT/root/tiny/DEBIAN" "$ROOT/root/tiny/opt/framewright"
printf 'Package: framewright\nVersion: %s\nArchitecture: all\nMaintainer: t <t@localhost>\nDescription: tiny\n' \
  "$TINY" > "$ROOT/root/tiny/DEBIAN/control"
echo "$TINY" > "$ROOT/root/tiny/opt/framewright/VERSION"
in_root dpkg-deb --root-owner-group --build /root/tiny /root/tiny.deb > /dev/null
site=$(in_root /opt/framewright/venv/bin/python -c "from pathlib import Path; from appliance.config import load_config
print(load_config(Path('/etc/framewright/site.yaml'))[0].site_name)")
in_root framewright bundle create --key /root/office/software.key --package /root/tiny.deb \
  --version "$TINY" --site "$site" --out /tmp/sw.fwb | sed 's/^/  /'
chmod 644 "$ROOT/tmp/sw.fwb"
spool "s.install(open('/tmp/sw.fwb', 'rb').read(), 'a' * 64)"
updater
[ "$(in_root stat -c %U:%G "/opt/framewright/releases/$TINY")" = root:root ] \
  || { echo "release $TINY is not root's"; exit 1; }
spool "s.request('switch', sys.argv[1], who='image-test')" "$VERSION"
updater
[ "$(in_root python3 -c 'import json; print(json.load(open("/opt/framewright/slots.json"))["trying"])')" = "$VERSION" ]
spool "s.request('good', sys.argv[1])" "$VERSION"
updater
in_root framewright update status | grep -q "\"good\": \"$VERSION\", \"trying\": null"
ownership_scan "after the updater ran"
step "security exposure of every shipped unit (at most $MAX_EXPOSURE)"
for unit in "$ROOT"/lib/systemd/system/framewright*.service; do
  name=$(basename "$unit")
  exposure=$(systemd-analyze security --offline=true --root="$ROOT" "$name" 2>/dev/null \
             | sed -n "s/.*Overall exposure level for $name: \([0-9.]*\).*/\1/p")
  echo "  $name: $exposure"
  awk -v e="$exposure" -v m="$MAX_EXPOSURE" 'BEGIN { exit !(e != "" && e <= m) }' \
    || { echo "exposure of $name: '$exposure', more than $MAX_EXPOSURE"; exit 1; }
done

step "upgrade to the same package relabelled N+1"
NEXT="$VERSION.1"
rm -rf "$WORK/next"
dpkg-deb -R "$DEB" "$WORK/next"
sed -i "s/^Version: .*/Version: $NEXT/" "$WORK/next/DEBIAN/control"
sed -i "s/$VERSION/$NEXT/g" "$WORK/next/DEBIAN/postinst"
echo "$NEXT" > "$WORK/next/opt/framewright/VERSION"
dpkg-deb --root-owner-group -Zgzip -z1 --build "$WORK/next" "$ROOT/tmp/framewright-next.deb" >/dev/null
rm -rf "$WORK/next"
conf_before=$(sha256sum "$ROOT/etc/framewright/site.yaml")
mkdir -p "$ROOT/run/systemd/system" "$ROOT/usr/local/sbin"  # as if systemd ran
printf '#!/bin/sh\necho "systemctl $*" >> /tmp/systemctl.log\n' > "$ROOT/usr/local/sbin/systemctl"
chmod 755 "$ROOT/usr/local/sbin/systemctl"
dpkg_in_root() {
  unshare -n chroot "$ROOT" env -i PATH=/usr/local/sbin:/usr/sbin:/usr/bin:/sbin:/bin HOME=/root \
    LANG=C.UTF-8 dpkg "$@" < /dev/null
}
WANTS=/etc/systemd/system/multi-user.target.wants/framewright.service
in_root test -L "$WANTS" || { echo "the service is not enabled after the first install"; exit 1; }
in_root test -L /etc/systemd/system/timers.target.wants/framewright-updater.timer \
  -a -L /etc/systemd/system/multi-user.target.wants/framewright-updater.path
systemctl --root="$ROOT" disable framewright.service  # offline, as an admin would
rm -f "$ROOT/tmp/systemctl.log"
dpkg_in_root -i /tmp/framewright-next.deb > "$WORK/upgrade.log" 2>&1 || { cat "$WORK/upgrade.log"; exit 1; }
[ "$(in_root readlink /opt/framewright/current)" = "releases/$NEXT" ]
in_root test -f "/opt/framewright/releases/$NEXT/venv/.complete"
[ "$(sha256sum "$ROOT/etc/framewright/site.yaml")" = "$conf_before" ] \
  || { echo "upgrade changed the admin's site.yaml"; exit 1; }
! ls "$ROOT"/etc/framewright/*.dpkg-* 2>/dev/null || { echo "conffile prompt leftovers"; exit 1; }
! in_root test -e "$WANTS" || { echo "the upgrade enabled a service the admin disabled"; exit 1; }
! grep -q "restart framewright.service" "$ROOT/tmp/systemctl.log" \
  || { echo "the upgrade restarted a disabled service"; exit 1; }
echo "  $VERSION -> $NEXT: current -> releases/$NEXT, site.yaml kept, no prompt, disabled service left alone"
systemctl --root="$ROOT" enable framewright.service
rm -f "$ROOT/tmp/systemctl.log"
dpkg_in_root -i /tmp/framewright-next.deb > "$WORK/upgrade.log" 2>&1 || { cat "$WORK/upgrade.log"; exit 1; }
grep -q "restart framewright.service" "$ROOT/tmp/systemctl.log" \
  || { cat "$ROOT/tmp/systemctl.log"; echo "an enabled service was not restarted"; exit 1; }
echo "  enabled service restarted on upgrade: $(grep -c . "$ROOT/tmp/systemctl.log") systemctl calls"
ownership_scan "after the upgrade"

step "remove, then purge"
dpkg_in_root -r framewright > "$WORK/remove.log" 2>&1 || { cat "$WORK/remove.log"; exit 1; }
for gone in /opt/framewright/current /opt/framewright/releases /opt/framewright/venv /usr/bin/framewright; do
  ! in_root test -e "$gone" -o -L "$gone" || { echo "remove left $gone"; exit 1; }
done
in_root test -s /etc/framewright/credentials/crew-pin -a -d /var/lib/framewright -a -f /etc/framewright/site.yaml
echo "  removed: releases, current, venv, /usr/bin/framewright gone; state, secrets, site.yaml kept"
dpkg_in_root -P framewright > "$WORK/purge.log" 2>&1 || { cat "$WORK/purge.log"; exit 1; }
for gone in /opt/framewright /var/lib/framewright /etc/framewright /lib/systemd/system/framewright.service; do
  ! in_root test -e "$gone" || { echo "purge left $gone: $(in_root find "$gone" | head -5)"; exit 1; }
done
! in_root dpkg -s framewright > /dev/null 2>&1 || { echo "framewright still known to dpkg"; exit 1; }
echo "  purged: /opt/framewright, /var/lib/framewright, /etc/framewright gone"
rm -rf "$ROOT/run/systemd/system" "$ROOT/usr/local/sbin/systemctl"
step "passed in $(( $(date +%s) - start )) s"
