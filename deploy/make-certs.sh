#!/bin/sh
# Make a lab CA and one certificate per role for the router deployment (deploy/zenoh/*.json5).
#   ./make-certs.sh [router-hostname]
# Writes into $CERTS_DIR (absolute, or relative to deploy/; default deploy/certs/): ca.pem, router.pem, and <role>.pem for the roles
# controller, console, viewer, twin, robot (the ROS 2 bridge), with the common names the router's ACL grants rights to
# (controller.bus.rights.DEFAULT_COMMON_NAMES; override with CN_CONTROLLER, CN_CONSOLE, CN_VIEWER,
# CN_TWIN, CN_ROBOT and pass the same names to `fovcam bus router-config --cn`). EC P-256 keys, mode 0600;
# keep ca-key.pem offline.
set -eu
cd "$(dirname "$0")"
DIR=${CERTS_DIR:-certs}
mkdir -p "$DIR" && chmod 700 "$DIR" && cd "$DIR"
ROUTER=${1:-robot-pc}
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null && chmod 600 "$1"; }
[ -f ca.pem ] || { key ca-key.pem; openssl req -x509 -key ca-key.pem -days 825 -subj "/CN=fovcam CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" -out ca.pem; }
sign() { # file-name CN subjectAltName
  key "$1-key.pem"
  openssl req -new -key "$1-key.pem" -subj "/CN=$2" -out "$1.csr"
  printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\nbasicConstraints=CA:FALSE\n' "$3" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 397 \
    -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}
sign router "$ROUTER" "DNS:$ROUTER,DNS:localhost,IP:127.0.0.1"
sign controller "${CN_CONTROLLER:-controller.fovcam.lan}" "DNS:${CN_CONTROLLER:-controller.fovcam.lan}"
sign console "${CN_CONSOLE:-console-1.fovcam.lan}" "DNS:${CN_CONSOLE:-console-1.fovcam.lan}"
sign viewer "${CN_VIEWER:-viewer-1.fovcam.lan}" "DNS:${CN_VIEWER:-viewer-1.fovcam.lan}"
sign twin "${CN_TWIN:-twin-1.fovcam.lan}" "DNS:${CN_TWIN:-twin-1.fovcam.lan}"
sign robot "${CN_ROBOT:-robot-1.fovcam.lan}" "DNS:${CN_ROBOT:-robot-1.fovcam.lan}"
rm -f ca.srl
echo "certificates in $(pwd)"
