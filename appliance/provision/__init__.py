"""`framewright provision`: first-boot set-up of a box (site files, secrets, CAN bring-up).

The work is split into steps, one module each, run in the order of :data:`STEPS`. A step
module defines ``add_arguments(parser)`` (its flags) and ``run(ctx) -> list[str]`` (what it
did, lines for the crew). Every step is idempotent: what exists is kept unless the operator
asks for a change, secrets are never regenerated unless rotated. To add a step (trusted
update keys, a TLS certificate, an MQTT client certificate), write a module with those two
functions and add its name to STEPS.
"""

from __future__ import annotations

#: step modules, run in this order
STEPS: tuple[str, ...] = (
    "appliance.provision.site",
    "appliance.provision.secrets",
    "appliance.provision.can",
    "appliance.provision.fleet",
    "appliance.updates.provision",
)
