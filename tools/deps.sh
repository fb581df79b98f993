# Sourced by tools/run and tools/check: installs the Debian packages the build needs, only
# those missing, with apt-get (as root, or through sudo).
fractal_packages=(build-essential cmake pkg-config libeigen3-dev libtbb-dev libgtest-dev libgmock-dev
  libbenchmark-dev libcli11-dev nlohmann-json3-dev libxxhash-dev python3 python3-numpy python3-matplotlib time)

fractal_install_dependencies() {
  local missing=()
  for p in "${fractal_packages[@]}"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  echo "tools: installing ${missing[*]}" >&2
  local sudo=()
  [ "$(id -u)" -ne 0 ] && sudo=(sudo)
  export DEBIAN_FRONTEND=noninteractive
  "${sudo[@]}" apt-get update -qq || { echo "tools: apt-get update failed" >&2; return 1; }
  "${sudo[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null ||
    { echo "tools: apt-get install ${missing[*]} failed" >&2; return 1; }
}

fractal_build_release() {
  cmake --preset release -DFRACTAL_BUILD_TESTS=ON -DFRACTAL_BUILD_BENCHMARKS=ON >/dev/null &&
    cmake --build --preset release -j "$(nproc)"
}
