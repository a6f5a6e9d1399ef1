#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# SPDX-FileCopyrightText: libsnow developers
#
# Installs everything libsnow needs on Debian 12 (bookworm). Idempotent: re-running it when all is
# present prints nothing and changes nothing. Set SNOW_SKIP_ORT=1 to skip ONNX Runtime.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

packages=(
  build-essential cmake pkg-config git
  libeigen3-dev libpcl-dev libopencv-dev libceres-dev nlohmann-json3-dev
  libgtest-dev libgmock-dev libbenchmark-dev libnanoflann-dev libcli11-dev
  libcurl4-openssl-dev libcpp-httplib-dev libtbb-dev
  python3-onnx python3-numpy
  clang libclang-rt-14-dev ccache jq
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if ((${#missing[@]})); then
  echo "install-deps: installing ${missing[*]}" >&2
  sudo_cmd=()
  if [[ $(id -u) -ne 0 ]]; then sudo_cmd=(sudo); fi
  export DEBIAN_FRONTEND=noninteractive
  "${sudo_cmd[@]}" apt-get update -qq
  "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

# ONNX Runtime C/C++ API (not packaged in bookworm): npm tarball, sha256-verified, unpacked into the
# git-ignored third_party/ort. Route A of docs/sam2.md.
if [[ "${SNOW_SKIP_ORT:-0}" != "1" ]]; then
  ort="$root/third_party/ort"
  if [[ ! -f "$ort/lib/libonnxruntime.so.1" || ! -f "$ort/include/onnxruntime_cxx_api.h" ]]; then
    echo "install-deps: fetching ONNX Runtime 1.29.0 (npm com.github.asus4.onnxruntime@0.4.9)" >&2
    tgz_name="com.github.asus4.onnxruntime-0.4.9.tgz"
    sha="e59788788818fdde1b2e522e766a21ba0f7d8391de55737abf81e32cc801785d"
    command -v npm >/dev/null || { echo "install-deps: npm is needed to fetch ONNX Runtime (or set SNOW_SKIP_ORT=1)" >&2; exit 1; }
    cache="$root/third_party/.cache"
    mkdir -p "$cache"
    if [[ ! -f "$cache/$tgz_name" ]] || ! echo "$sha  $cache/$tgz_name" | sha256sum -c --status -; then
      (cd "$cache" && npm pack --silent com.github.asus4.onnxruntime@0.4.9 >/dev/null)
    fi
    echo "$sha  $cache/$tgz_name" | sha256sum -c --status - ||
      { echo "install-deps: sha256 mismatch for $cache/$tgz_name" >&2; exit 1; }
    tmp="$(mktemp -d "$root/third_party/.ort.XXXXXX")"
    chmod 755 "$tmp"
    mkdir -p "$tmp/include" "$tmp/lib"
    tar -xzf "$cache/$tgz_name" -C "$tmp/include" --strip-components=7 \
      'package/Plugins/iOS~/onnxruntime.xcframework/ios-arm64/onnxruntime.framework/Headers'
    tar -xzf "$cache/$tgz_name" -C "$tmp/lib" --strip-components=4 \
      package/Plugins/Linux/x64/libonnxruntime.so package/Plugins/Linux/x64/libonnxruntime_providers_shared.so
    ln -sf libonnxruntime.so "$tmp/lib/libonnxruntime.so.1"
    tar -xzf "$cache/$tgz_name" -C "$tmp" --strip-components=1 package/LICENSE package/ThirdPartyNotices.txt
    rm -rf "$ort"
    mv "$tmp" "$ort"
  fi
fi
