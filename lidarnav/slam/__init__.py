"""2D localisation and mapping: PL-ICP scan matching, LiDAR odometry, occupancy grids, relation metrics.

Modules are imported on demand (``from lidarnav.slam.icp2d import match_scans``) so that importing the
package stays cheap for the CLI.
"""
