"""The `geometric` agent back-end: deterministic, offline Match and Filter agents.

backend (the AgentBackend), filter and match (design-aligned mode), base (base mode),
evidence (per-member depth evidence) and geometry (projection helpers).
"""

from appliance.agents.geometric.backend import GeometricBackend, GeometricParams

__all__ = ["GeometricBackend", "GeometricParams"]
