"""Stock autopilots (ArduPlane, PX4) flown by the formation agent: command mapping, safety
limits, and the agent that sits between an autopilot and the station."""
