#!/usr/bin/env bash
# Makes a private CA and TLS certificates for reconfleet's zenoh links (openssl).
#   deploy/make-certs.sh OUT_DIR [NAME...]
# Writes OUT_DIR/ca.pem, ca-key.pem and, for the daemon and each NAME (default: operator viewer),
# NAME.pem + NAME-key.pem signed by the CA. Every certificate carries SAN DNS:localhost and
# IP:127.0.0.1 (zenoh checks the name on connect) and CN=NAME (usable as an ACL subject by
# cert_common_names with mutual TLS). Keys are EC P-256, mode 600. Existing files are kept.
set -euo pipefail
out="${1:?usage: make-certs.sh OUT_DIR [NAME...]}"
shift || true
if [ $# -gt 0 ]; then names=(daemon "$@"); else names=(daemon operator viewer); fi
days="${RECONFLEET_CERT_DAYS:-825}"
command -v openssl >/dev/null || { echo "make-certs.sh: openssl not found" >&2; exit 1; }
mkdir -p "$out"
umask 077
if [ ! -f "$out/ca.pem" ]; then
  openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -days "$days" \
    -subj "/CN=reconfleet-ca" -keyout "$out/ca-key.pem" -out "$out/ca.pem" \
    -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
    2>/dev/null
fi
ext="$(mktemp)"
trap 'rm -f "$ext" "$out"/*.csr' EXIT
cat >"$ext" <<EXT
basicConstraints=CA:FALSE
keyUsage=critical,digitalSignature,keyEncipherment
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:localhost,IP:127.0.0.1
EXT
for n in "${names[@]}"; do
  [ -f "$out/$n.pem" ] && continue
  openssl req -newkey ec -pkeyopt ec_paramgen_curve:P-256 -nodes -subj "/CN=$n" \
    -keyout "$out/$n-key.pem" -out "$out/$n.csr" 2>/dev/null
  openssl x509 -req -in "$out/$n.csr" -CA "$out/ca.pem" -CAkey "$out/ca-key.pem" \
    -CAcreateserial -days "$days" -extfile "$ext" -out "$out/$n.pem" 2>/dev/null
done
chmod 644 "$out"/*.pem
chmod 600 "$out"/*-key.pem
echo "certificates in $out: ca.pem ${names[*]/%/.pem}"
