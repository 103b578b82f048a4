#!/usr/bin/env bash
# Unpack Mesa 25 lavapipe (Debian bookworm-backports' mesa-vulkan-drivers) into .mesa25/ beside
# the system driver, without installing it: the system keeps Mesa 22.3, and a command picks the
# newer driver by its environment. Prints the two variables to set:
#
#     bash tools/mesa25.sh
#     eval "$(bash tools/mesa25.sh --env)"     # then: vkvol info, vkvol bench, tools/peers.py ...
#
# Needs network access to Debian's archive (it runs its own apt lists under .mesa25/apt, so the
# system's sources stay as they are). Idempotent.
set -euo pipefail
cd "$(dirname "$0")/.."
root="$PWD/.mesa25"
libdir="$root/usr/lib/x86_64-linux-gnu"
icd="$root/lvp_icd.json"

if [ ! -f "$icd" ]; then
    apt_dir="$root/apt"
    mkdir -p "$apt_dir/lists/partial" "$apt_dir/archives/partial"
    # backports for the driver and the libdrm it needs (>= 2.4.121; bookworm has 2.4.114)
    printf 'deb http://deb.debian.org/debian bookworm-backports main\n' > "$apt_dir/sources.list"
    opts=(-o "Dir::Etc::SourceList=$apt_dir/sources.list" -o "Dir::Etc::SourceParts=/dev/null"
          -o "Dir::State::Lists=$apt_dir/lists" -o "Dir::Cache::Archives=$apt_dir/archives")
    apt-get "${opts[@]}" update -qq
    # apt-get download writes into the current folder; as root it warns that _apt cannot, harmlessly
    (cd "$apt_dir/archives" && apt-get "${opts[@]}" download -qq \
        mesa-vulkan-drivers/bookworm-backports libdrm2/bookworm-backports libdrm-amdgpu1/bookworm-backports)
    for deb in "$apt_dir"/archives/*.deb; do
        dpkg-deb -x "$deb" "$root"
    done
    # The package's ICD file names the system path; point a copy at the unpacked library.
    sed "s|\"library_path\": *\"[^\"]*\"|\"library_path\": \"$libdir/libvulkan_lvp.so\"|" \
        "$root"/usr/share/vulkan/icd.d/lvp_icd*.json > "$icd"
fi

if [ "${1:-}" = "--env" ]; then
    echo "export VK_ICD_FILENAMES=$icd LD_LIBRARY_PATH=$libdir\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
else
    echo "Mesa 25 lavapipe unpacked in $root; use it with:"
    echo "  VK_ICD_FILENAMES=$icd LD_LIBRARY_PATH=$libdir vkvol info"
fi
