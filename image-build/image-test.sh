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
# 4. systemd-analyze security --offline=true exposure of the main unit (fails above 2.5).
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
for unit in "$ROOT"/lib/systemd/system/framewright*.service; do
  name=$(basename "$unit")
  [[ $name == *@.service ]] && name=${name/@/@sdb1}
  out=$(systemd-analyze verify --root="$ROOT" "/lib/systemd/system/$name" 2>&1 \
        | grep -v -e "^$" -e "Cannot add dependency job" || true)
  if [ -n "$out" ]; then echo "$out"; echo "verify $name: not clean"; exit 1; fi
  echo "  $name: clean"
done
exposure=$(systemd-analyze security --offline=true --root="$ROOT" framewright.service 2>/dev/null \
           | sed -n 's/.*Overall exposure level for framewright.service: \([0-9.]*\).*/\1/p')
step "security exposure of framewright.service: $exposure (at most $MAX_EXPOSURE)"
awk -v e="$exposure" -v m="$MAX_EXPOSURE" 'BEGIN { exit !(e != "" && e <= m) }'
step "passed in $(( $(date +%s) - start )) s"
