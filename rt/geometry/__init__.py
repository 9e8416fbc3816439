"""Geometry kernels: numba ``njit(cache=True, nogil=True)`` functions, each beside a plain
numpy reference (``*_np``) that the tests hold them equal to.

Modules: ``deproject`` (paper eq. 1, robust depth sample, box -> point cloud),
``depth_window`` (depth threshold segmentation), ``kmeans`` (k = 2 object/background split),
``object_shape`` (position and PCA-aligned 3D size, hidden-depth completion),
``support_plane`` (table plane RANSAC, points above it, k-means split gap),
``plane_box`` (the plane-aligned object box, isolated-point filter), ``marker`` (white-marker wrist
tracking), ``hand_angles`` (palm plane and the alpha angles); ``synthetic_scene`` ray-casts
RGB-D test scenes (tests and benchmarks only); ``vectors`` (``cross3``, for per-sample
Python code). Kernels write into
caller-provided, preallocated outputs and allocate nothing. See docs/perception.md.
"""
