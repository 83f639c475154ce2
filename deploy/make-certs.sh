#!/bin/sh
# Make a lab CA and the certificates deploy/zenoh/*.json5 expect, under deploy/certs/.
#   ./make-certs.sh [router-hostname] [console-CN ...]
# Defaults: router "robot-pc", one console "console-1.fovcam.lan". Keys are 0600; keep ca-key.pem offline.
set -eu
cd "$(dirname "$0")"
mkdir -p certs && cd certs
ROUTER=${1:-robot-pc}; [ $# -gt 0 ] && shift
[ -f ca.pem ] || openssl req -x509 -newkey rsa:3072 -nodes -days 825 -subj "/CN=fovcam CA" \
  -keyout ca-key.pem -out ca.pem
sign() { # name CN san
  openssl req -newkey rsa:3072 -nodes -subj "/CN=$2" -keyout "$1-key.pem" -out "$1.csr"
  printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\n' "$3" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca-key.pem -CAcreateserial -days 397 \
    -extfile "$1.ext" -out "$1.pem"
  rm -f "$1.csr" "$1.ext"; chmod 600 "$1-key.pem"
}
sign router "$ROUTER" "DNS:$ROUTER,DNS:localhost,IP:127.0.0.1"
[ $# -gt 0 ] || set -- console-1.fovcam.lan
first=1
for cn in "$@"; do
  name=console; [ $first = 1 ] || name="console-$cn"; first=0
  sign "$name" "$cn" "DNS:$cn"
done
chmod 600 ca-key.pem
echo "certificates in $(pwd)"
