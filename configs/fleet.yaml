# `framewright fleet`: the office's fleet page over the MQTT broker (keys: appliance/fleet/settings.py).
# Certificates: `framewright fleet ca --out ca/` once, then `framewright fleet issue --ca ca/
# --office --out office/` for this page and `--broker HOST` for the broker.
broker:
  host: localhost
  port: 8883
  tls:
    ca_file: office/ca.crt
    cert_file: office/office.crt
    key_file: office/office.key
host: 127.0.0.1
port: 8090
