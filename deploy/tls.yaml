# TLS on the bus: the router listens on tls/ and every container checks its certificate.
#   deploy/compose-up.sh -f deploy/tls.yaml     # makes deploy/secrets/tls once, if missing
# compose-up.sh writes this file into .env's COMPOSE_FILE, so every later plain `docker
# compose ...` (ps, run --rm teacher, up, down) keeps TLS: nothing falls back to tcp/.
# Off again: deploy/compose-up.sh --no-tls. Certificates by hand:
#   deploy/make-certs.sh deploy/secrets/tls [HOST ...]
# Clients elsewhere: APPRENTICE_ZENOH_TLS_CA=deploy/secrets/tls/ca.pem and tls/HOST:7447.
x-tls: &tls
  APPRENTICE_ZENOH_CONNECT: tls/router:7447
  APPRENTICE_ZENOH_TLS_CA: /run/secrets/ca.pem

services:
  router:
    # The router's healthcheck reads the same path, so it checks over TLS too.
    volumes:
      - ./deploy/zenohd-tls.json5:/etc/zenoh/zenohd.json5:ro
    secrets: [zenoh-users, ca.pem, router.pem, router-key.pem]
  robot: { environment: *tls, secrets: [robot-password, ca.pem] }
  features: { environment: *tls, secrets: [features-password, ca.pem] }
  segmenter: { environment: *tls, secrets: [segmenter-password, ca.pem] }
  skills: { environment: *tls, secrets: [skills-password, ca.pem] }
  mirror: { environment: *tls, secrets: [mirror-password, ca.pem] }
  console: { environment: *tls, secrets: [console-password, ca.pem] }
  teacher: { environment: *tls, secrets: [teacher-password, ca.pem] }

secrets:
  ca.pem:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/tls/ca.pem
  router.pem:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/tls/router.pem
  router-key.pem:
    file: ${APPRENTICE_SECRETS:-./deploy/secrets}/tls/router-key.pem
