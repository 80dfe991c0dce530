#!/usr/bin/env bash
# DROM's two front doors (see README.md):
#   ./run.sh demo    set up what is missing, then run the main job on the bundled skills
#   ./run.sh test    set up what is missing, then run every test
# Set-up is idempotent: each step checks before it installs, and everything fetched goes
# into the cache (DROM_HOME, default ~/.cache/drom). Builds go to CARGO_TARGET_DIR
# (default ~/.cache/drom/target) so that repeated runs and CI reuse them.
set -euo pipefail
cd "$(dirname "$0")"

export DROM_HOME="${DROM_HOME:-$HOME/.cache/drom}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/drom/target}"
mkdir -p "$DROM_HOME" "$CARGO_TARGET_DIR"

say() { printf '\033[1m==> %s\033[0m\n' "$*"; }

setup() {
    if ! command -v cargo >/dev/null 2>&1; then
        echo "error: cargo not found; install a Rust toolchain (rustup) first" >&2
        exit 1
    fi
    if ! command -v cc >/dev/null 2>&1; then
        say "installing a C compiler (build-essential)"
        apt-get update -qq && apt-get install -y -qq build-essential
    fi
}

demo() {
    setup
    say "building drom (release)"
    cargo build --release --locked -p drom-cli
    local drom="$CARGO_TARGET_DIR/release/drom"
    say "validating skill folders"
    "$drom" skills
    say "augmenting demos into datasets (cached in $DROM_HOME/datasets)"
    "$drom" augment
    say "plotting each skill"
    for dir in skills/*/; do
        [ -f "$dir/skill.yaml" ] && "$drom" plot --skill "$(basename "$dir")"
    done
    say "done: datasets in $DROM_HOME/datasets, plots in $DROM_HOME/plots"
}

tests() {
    setup
    say "running the tests"
    local log
    log="$(mktemp)"
    local status=0
    cargo test --workspace --locked 2>&1 | tee "$log" || status=$?
    # One closing line over every test binary: "N passed, N failed".
    awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
         END { printf "tests: %d passed, %d failed\n", p, f }' "$log"
    rm -f "$log"
    return "$status"
}

case "${1:-}" in
    demo) demo ;;
    test) tests ;;
    *)
        echo "usage: ./run.sh demo | test" >&2
        exit 2
        ;;
esac
