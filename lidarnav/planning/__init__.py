"""Planning: costmaps, A* and the improved bidirectional A*, IDLE waypoints, DWA, pure pursuit, PID."""
