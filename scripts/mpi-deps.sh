#!/usr/bin/env bash
# Makes sure MPI (Open MPI) and libclang are installed for aimd-mpi (docs/scale-out.md):
# installs them when missing and this is root with apt-get; exits 0 when they are present
# afterwards, 1 (after printing the install command) when they are not.
# Idempotent and quiet when everything is there.
PACKAGES="libopenmpi-dev openmpi-bin libclang-dev"
have() {
    command -v mpirun >/dev/null 2>&1 && command -v mpicc >/dev/null 2>&1 &&
        { ldconfig -p 2>/dev/null | grep -q 'libclang'; }
}
if have; then
    exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing $PACKAGES (apt-get) for aimd-mpi"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $PACKAGES >/dev/null 2>&1; then
        apt-get update -qq >/dev/null 2>&1 &&
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $PACKAGES >/dev/null 2>&1
    fi
fi
if have; then
    exit 0
fi
echo "MPI or libclang is missing; install them with: sudo apt-get install -y $PACKAGES" >&2
exit 1
