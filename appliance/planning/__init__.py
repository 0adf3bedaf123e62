"""Planning subsystem."""

from appliance.errors import FramewrightError


class PlanningError(FramewrightError):
    """Root of the planning subsystem's errors."""
