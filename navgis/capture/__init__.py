"""Live capture from the rig's devices (SCIP 2.0 lasers, NMEA GPS): see the capture issue."""
