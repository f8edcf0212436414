# reconfleet config: the daemon behind TLS + user/password + ACL (operators command, viewers watch;
# nobody but the daemon may publish, delete, answer queries or declare liveliness tokens on the
# fleet's keys: docs/zenoh-keyspace.md, "Key-space rules").
# 1. deploy/make-certs.sh /etc/reconfleet/certs
# 2. /etc/reconfleet/zenoh-users.txt (chmod 600), one user:password a line, no comments:
#      operator:<a long random password>
#      viewer:<another one>
# 3. reconfleet daemon -c deploy/reconfleet-secure.yaml
# Everything not given here takes the defaults (the built-in demo scene, three PX4 SITL
# vehicles on udpin://127.0.0.1:14540..14542).
fleet_id: default
missions_dir: /var/lib/reconfleet/missions
zenoh:
  mode: peer
  listen: ["tls/127.0.0.1:7447"]
  lease_ms: 2000
  security:
    users_file: /etc/reconfleet/zenoh-users.txt
    operators: [operator]
    viewers: [viewer]
    tls:
      root_ca_certificate: /etc/reconfleet/certs/ca.pem
      certificate: /etc/reconfleet/certs/daemon.pem
      private_key: /etc/reconfleet/certs/daemon-key.pem
daemon:
  on_signal: land        # or: return (fly the return legs home, then land)
  signal_hold_s: 2.0
  status_rate_hz: 4.0
  telemetry_rate_hz: 10.0
