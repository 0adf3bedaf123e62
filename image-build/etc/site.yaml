# /etc/framewright/site.yaml: the box's site configuration (a conffile; `framewright
# provision` rewrites it from answers). Every key: appliance/config.py and the settings.py
# of each subsystem; check it with `framewright run --config /etc/framewright/site.yaml
# --validate-config`.
site_name: Framewright
design: /usr/share/framewright/designs/reference-frame.dxf
workcell: workcell.yaml
camera:
  type: realsense
service:
  http:
    host: 0.0.0.0
    port: 8080
    lan_read_only: true
