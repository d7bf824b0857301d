"""Readers and writers of recorded data: point clouds (PCD, PLY, KITTI .bin, .npy)."""
