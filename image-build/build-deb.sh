#!/usr/bin/env bash
# `make image`: dist/framewright_<version>_<arch>.deb for the machine this runs on.
#
# The app and every dependency go into the package as wheels (the wheelhouse): binary wheels
# downloaded from PyPI and checked against the hashes of the committed lock file
# (image-build/lock/<arch>-py<XY>.txt, `make lock`), sdists (llama-cpp-python,
# systemd-python) checked the same way and built here. requirements.lock in the package pins
# the exact wheel files by sha256; the postinst makes the first release,
# /opt/framewright/releases/<version>/venv, from them with no index (no network) and points
# /opt/framewright/current at it (the layout software updates switch, appliance/updates/slots.py). Environment: PY (python that builds; its version is the box's),
# ARCH (Debian architecture, default this machine's), CMAKE_ARGS (llama.cpp flags),
# EXTRA_WHEELS (a folder of wheels built here that PyPI lacks, added to the wheelhouse).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
ARCH=${ARCH:-$(dpkg --print-architecture)}
PYV=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
LOCK=${LOCK:-image-build/lock/${ARCH}-py${PYV/./}.txt}
WORK=build/image
ROOT=$WORK/root
[ -f "$LOCK" ] || { echo "build-deb: no lock file $LOCK (make lock on such a host)" >&2; exit 2; }
if [ "$(dpkg --print-architecture)" != "$ARCH" ]; then
  echo "build-deb: $ARCH wheels are built on an $ARCH host (this is $(dpkg --print-architecture))" >&2
  exit 2
fi
if [ -z "${CMAKE_ARGS:-}" ]; then
  case "$ARCH" in
    # no native CPU detection (the box is not the build host): AVX2/FMA/F16C, no AMX
    amd64) CMAKE_ARGS="-DGGML_NATIVE=OFF -DGGML_AVX2=ON -DGGML_FMA=ON -DGGML_F16C=ON" ;;
    # a Jetson with JetPack: the CUDA build (Orin is compute capability 8.7)
    arm64) if command -v nvcc >/dev/null 2>&1 || [ -x /usr/local/cuda/bin/nvcc ]; then
             CMAKE_ARGS="-DGGML_CUDA=on -DCMAKE_CUDA_ARCHITECTURES=87 -DGGML_NATIVE=OFF"
             export PATH=/usr/local/cuda/bin:$PATH
           else CMAKE_ARGS="-DGGML_NATIVE=OFF"; fi ;;
  esac
fi
export CMAKE_ARGS
if [ "$ARCH" = arm64 ]; then EXTRAS="llm systemd ur"; else EXTRAS="realsense llm systemd ur ifc"; fi
"$PY" image-build/lock-check.py "$LOCK" $EXTRAS || exit 2
rm -rf "$WORK"
mkdir -p "$WORK/wheels" dist
echo "build-deb: wheels for $ARCH, Python $PYV, lock $LOCK (CMAKE_ARGS=$CMAKE_ARGS)"
"$PY" -m pip wheel -q --disable-pip-version-check --no-deps -w "$WORK/wheels" .
"$PY" -m pip wheel -q --disable-pip-version-check --require-hashes -r "$LOCK" -w "$WORK/wheels"
if [ -n "${EXTRA_WHEELS:-}" ]; then  # wheels built on this host (the Jetson's pyrealsense2)
  cp "$EXTRA_WHEELS"/*.whl "$WORK/wheels/"
fi
APP_WHEEL=$(ls "$WORK"/wheels/framewright-*.whl)
VERSION=$(basename "$APP_WHEEL" | cut -d- -f2)
# the install lock: every shipped file by name, version and sha256
for wheel in "$WORK"/wheels/*.whl; do
  name=$(basename "$wheel" | cut -d- -f1); ver=$(basename "$wheel" | cut -d- -f2)
  echo "$name==$ver --hash=sha256:$(sha256sum "$wheel" | cut -d' ' -f1)"
done | sort > "$WORK/requirements.lock"

B=image-build
install -d "$ROOT/DEBIAN" "$ROOT/opt/framewright" "$ROOT/usr/bin" "$ROOT/etc/framewright"
cp -r "$WORK/wheels" "$ROOT/opt/framewright/wheels"
install -m 644 "$WORK/requirements.lock" README.md "$ROOT/opt/framewright/"
echo "$VERSION" > "$ROOT/opt/framewright/VERSION"
ln -s /opt/framewright/current/venv/bin/framewright "$ROOT/usr/bin/framewright"
install -D -m 644 -t "$ROOT/lib/systemd/system" $B/systemd/*.service $B/systemd/*.path $B/systemd/*.timer
install -D -m 644 -t "$ROOT/lib/udev/rules.d" $B/udev/99-framewright.rules
install -D -m 644 $B/sysusers.d/framewright.conf "$ROOT/usr/lib/sysusers.d/framewright.conf"
install -D -m 644 $B/tmpfiles.d/framewright.conf "$ROOT/usr/lib/tmpfiles.d/framewright.conf"
install -m 644 $B/etc/site.yaml configs/workcell.yaml "$ROOT/etc/framewright/"
install -D -m 644 -t "$ROOT/usr/share/framewright/designs" configs/designs/reference-frame.dxf
install -D -m 644 -t "$ROOT/usr/share/framewright/network" $B/network/*.network
install -D -m 644 -t "$ROOT/usr/share/framewright/overlays" $B/overlays/*.dts
printf '/etc/framewright/site.yaml\n/etc/framewright/workcell.yaml\n' > "$ROOT/DEBIAN/conffiles"
for script in postinst prerm postrm; do
  sed -e "s/@VERSION@/$VERSION/g" "$B/debian/$script" > "$ROOT/DEBIAN/$script"
  chmod 755 "$ROOT/DEBIAN/$script"
done
NEXT="${PYV%.*}.$(( ${PYV#*.} + 1 ))"
sed -e "s/@VERSION@/$VERSION/" -e "s/@ARCH@/$ARCH/" -e "s/@PY@/$PYV/" -e "s/@PYNEXT@/$NEXT/" \
    -e "s/@SIZE@/$(du -sk "$ROOT" | cut -f1)/" $B/debian/control > "$ROOT/DEBIAN/control"
DEB="dist/framewright_${VERSION}_${ARCH}.deb"
dpkg-deb --root-owner-group -Zgzip -z1 --build "$ROOT" "$DEB" >/dev/null
echo "build-deb: $DEB ($(du -h "$DEB" | cut -f1), $(ls "$WORK"/wheels | wc -l) wheels)"
