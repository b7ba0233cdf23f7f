#!/usr/bin/env bash
# Makes sure Mosquitto (the MQTT broker that the MQTT tests and benchmarks start on loopback
# ports of their own) and openssl (the TLS test makes its certificates with it) are
# installed: installs Debian's packages when missing and this is root with apt-get; exits 0
# when they are present afterwards, 1 (after printing the install command) when they are
# not. Idempotent and quiet when everything is there.
PACKAGES="mosquitto openssl"
have() {
    { command -v mosquitto >/dev/null 2>&1 || [ -x /usr/sbin/mosquitto ]; } && command -v openssl >/dev/null 2>&1
}
if have; then
    exit 0
fi
if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    echo "installing $PACKAGES (apt-get) for the MQTT tests"
    if ! DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $PACKAGES >/dev/null 2>&1; then
        apt-get update -qq >/dev/null 2>&1 &&
            DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $PACKAGES >/dev/null 2>&1
    fi
    # Debian starts the packaged service; the tests run brokers of their own.
    if command -v systemctl >/dev/null 2>&1 && systemctl is-active --quiet mosquitto 2>/dev/null; then
        systemctl stop mosquitto >/dev/null 2>&1 || true
    fi
fi
if have; then
    exit 0
fi
echo "Mosquitto is missing; install it with: sudo apt-get install -y $PACKAGES" >&2
exit 1
