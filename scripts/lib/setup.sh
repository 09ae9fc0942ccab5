# Shared set-up for scripts/demo and scripts/test (sourced, not run).
#
# The renderer draws with wgpu on Vulkan. On a machine without a GPU driver that is Mesa's
# software rasteriser lavapipe (Debian/Ubuntu: libvulkan1 + mesa-vulkan-drivers). These
# functions install it when it is missing and we may, and say what to install when we may not.

ctwin_note() { printf 'ctwin: %s\n' "$*" >&2; }

ctwin_require_cargo() {
  if ! command -v cargo >/dev/null 2>&1; then
    ctwin_note "cargo not found: install Rust 1.95 (https://rustup.rs) and try again."
    exit 1
  fi
}

# Without a desktop session XDG_RUNTIME_DIR is unset and the Vulkan loader's Wayland probe prints
# "error: XDG_RUNTIME_DIR is invalid or not set" before every render (the tests render in their
# own processes). Point it at a private folder; `ctwin` itself does the same.
ctwin_ensure_runtime_dir() {
  if [ -z "${XDG_RUNTIME_DIR:-}" ] || [ ! -d "${XDG_RUNTIME_DIR}" ]; then
    XDG_RUNTIME_DIR="${TMPDIR:-/tmp}/ctwin-runtime-$(id -u)"
    mkdir -p -m 700 "$XDG_RUNTIME_DIR"
    export XDG_RUNTIME_DIR
  fi
}

# A Vulkan loader and at least one installable client driver (ICD) manifest.
ctwin_have_vulkan_driver() {
  # Read the whole cache first: `ldconfig -p | grep -q` can fail under `pipefail` when grep
  # exits early and ldconfig dies of SIGPIPE.
  local cache
  cache=$(ldconfig -p 2>/dev/null || true)
  case "$cache" in *libvulkan.so.1*) ;; *) return 1 ;; esac
  [ -n "${VK_DRIVER_FILES:-}${VK_ICD_FILENAMES:-}" ] && return 0
  local d
  for d in /usr/share/vulkan/icd.d /etc/vulkan/icd.d /usr/local/share/vulkan/icd.d \
           "${XDG_DATA_HOME:-${HOME:-/root}/.local/share}/vulkan/icd.d"; do
    ls "$d"/*.json >/dev/null 2>&1 && return 0
  done
  return 1
}

ctwin_ensure_vulkan_driver() {
  if ctwin_have_vulkan_driver; then
    return 0
  fi
  if [ -n "${CTWIN_SKIP_VULKAN_SETUP:-}" ]; then
    ctwin_note "no Vulkan driver found; CTWIN_SKIP_VULKAN_SETUP is set, so not installing one (rendering will fail)."
    return 0
  fi
  local sudo
  if ! sudo=$(ctwin_root_prefix); then
    ctwin_note "no Vulkan driver found, and installing one needs root. Please run:"
    ctwin_note "    sudo apt-get install libvulkan1 mesa-vulkan-drivers"
    ctwin_note "(or install your GPU's Vulkan driver), then run this command again."
    exit 1
  fi
  if ! command -v apt-get >/dev/null 2>&1; then
    ctwin_note "no Vulkan driver found and no apt-get here. Install the Vulkan loader and Mesa's"
    ctwin_note "lavapipe driver with your package manager (Fedora: vulkan-loader mesa-vulkan-drivers;"
    ctwin_note "Arch: vulkan-icd-loader vulkan-swrast), then run this command again."
    exit 1
  fi
  ctwin_note "no Vulkan driver found: installing Mesa's software driver (libvulkan1 mesa-vulkan-drivers)..."
  ctwin_apt_install "$sudo" libvulkan1 mesa-vulkan-drivers
  if ! ctwin_have_vulkan_driver; then
    ctwin_note "installed libvulkan1 and mesa-vulkan-drivers, but still no Vulkan driver is visible."
    exit 1
  fi
  ctwin_note "Vulkan driver installed."
}

# The window's toolkit (the sandbox, and the kittest harness that tests it) builds wgpu's GL
# backend, whose Wayland bindings find libwayland-client through pkg-config at build time
# (Debian/Ubuntu: libwayland-dev). Installed when missing and we may.
ctwin_ensure_build_deps() {
  if command -v pkg-config >/dev/null 2>&1 && pkg-config --exists wayland-client 2>/dev/null; then
    return 0
  fi
  local sudo
  if ! sudo=$(ctwin_root_prefix); then
    ctwin_note "building needs libwayland-client's development files. Please run:"
    ctwin_note "    sudo apt-get install libwayland-dev pkg-config"
    exit 1
  fi
  if ! command -v apt-get >/dev/null 2>&1; then
    ctwin_note "building needs libwayland-client's development files and pkg-config"
    ctwin_note "(Fedora: wayland-devel pkgconf; Arch: wayland pkgconf); install them and run this again."
    exit 1
  fi
  ctwin_note "installing the build's system libraries (libwayland-dev pkg-config)..."
  ctwin_apt_install "$sudo" libwayland-dev pkg-config
}

# CI's build from a clean clone: no incremental state to keep (it only costs there), and
# mold as the linker when it is installed or can be (the ~30 test binaries each link the
# whole tree; mold links them in a fraction of GNU ld's time). Both change how the tree is
# built, never what it computes. Only .ci/run calls this: RUSTFLAGS are part of every
# crate's fingerprint, so a developer's own cargo and scripts/test keep sharing one build.
ctwin_ci_build_settings() {
  export CARGO_INCREMENTAL=0
  if ! command -v mold >/dev/null 2>&1; then
    local sudo
    if sudo=$(ctwin_root_prefix) && command -v apt-get >/dev/null 2>&1; then
      ctwin_note "installing mold, the linker CI uses..."
      ctwin_apt_install "$sudo" mold
    fi
  fi
  if command -v mold >/dev/null 2>&1; then
    export RUSTFLAGS="${RUSTFLAGS:+$RUSTFLAGS }-C link-arg=-fuse-ld=mold"
    ctwin_note "linking with $(mold --version | head -n 1)"
  else
    ctwin_note "mold not available: linking with the system linker"
  fi
}

# CI's cache of the dependencies' build between runs (scripts/lib/ci-cache.py), in
# $CTWIN_CI_CACHE (default ~/.cache/ctwin-ci; CTWIN_CI_CACHE=off for none). Its key is what
# decides the dependencies' builds: the lock file, the compiler, the flags and the profiles.
ctwin_ci_cache_key() {
  { cat Cargo.lock; rustc -vV; echo "${RUSTFLAGS:-}"; sed -n '/^\[profile/,$p' Cargo.toml; } \
    | sha256sum | cut -c1-16
}

ctwin_ci_cache() { # restore|save
  local root="${CTWIN_CI_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/ctwin-ci}"
  [ "$root" = off ] && return 0
  python3 scripts/lib/ci-cache.py "$1" "$root" "$(ctwin_ci_cache_key)" \
    || ctwin_note "the build cache could not $1 (CI goes on without it)"
}

# The prefix that runs apt-get as root here: nothing as root, "sudo -n" with password-less
# sudo; fails when neither.
ctwin_root_prefix() {
  if [ "$(id -u)" -eq 0 ]; then
    echo ""
  elif command -v sudo >/dev/null 2>&1 && sudo -n true 2>/dev/null; then
    echo "sudo -n"
  else
    return 1
  fi
}

# Install Debian packages quietly with the root prefix $1; on failure show the log's end and
# exit.
ctwin_apt_install() {
  local sudo="$1"
  shift
  export DEBIAN_FRONTEND=noninteractive
  local log
  log=$(mktemp -t ctwin-apt.XXXXXX)
  if ! { $sudo apt-get update -qq && $sudo apt-get install -y -qq --no-install-recommends "$@"; } \
         >"$log" 2>&1; then
    tail -n 20 "$log" >&2
    ctwin_note "installing $* failed (log above, in full at $log)"
    exit 1
  fi
  rm -f "$log"
}

# The Python client's virtual environment, target/python-venv (made once; the pinned packages
# of python/pyproject.toml and python/constraints.txt from PyPI, the package itself editable).
# Prints the venv's python.
ctwin_ensure_python_venv() {
  local venv=target/python-venv
  local stamp="$venv/.ctwin-installed"
  local want
  want=$(cat python/pyproject.toml python/constraints.txt | sha256sum | cut -d' ' -f1)
  if [ ! -x "$venv/bin/python" ]; then
    command -v python3 >/dev/null || { ctwin_note "python3 not found: install Python 3.11 or later"; return 1; }
    python3 -m venv "$venv" >&2 || { ctwin_note "python3 -m venv failed (on Debian: apt-get install python3-venv)"; return 1; }
  fi
  if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    ctwin_note "installing the Python client's packages into $venv..."
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
      -c python/constraints.txt -e "./python[test]" >&2 || return 1
    echo "$want" > "$stamp"
  fi
  echo "$venv/bin/python"
}
