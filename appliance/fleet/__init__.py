"""Many cells: store-and-forward telemetry and signed design offers over MQTT, and a fleet view.

The box publishes under ``framewright/<site>/<cell>/...`` through a queue kept in its SQLite
store, so it works with no broker and loses nothing it acknowledged; the office sees every cell
on the fleet page and offers designs as signed bundles.
"""
