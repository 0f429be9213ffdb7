"""From a depth camera to the object a push plans on (``docs/perception.md``).

    K = Intrinsics.from_fovy(640, 480, 58.0)
    depth = load_depth("frame.png")                                   # (H, W) m
    points = backproject(depth, K, T_world_cam)                       # (N, 3) world
    seen = perceive_points(points)                                    # Perceived
    seen.mesh, seen.cloud_obj, seen.placement                         # object frame, pose

- ``camera``: pinhole intrinsics, camera poses (OpenCV axes), back-projection;
- ``depth_io``: depth images and masks from files (16-bit PNG in mm, ``.npy`` in m);
- ``render``: a depth image of a mesh on the table rendered with MuJoCo;
- ``noise``: a structured-light / stereo camera's depth noise and edge dropout;
- ``segment``: the table plane (RANSAC) and the object above it (DBSCAN);
- ``reconstruct``: a closed mesh of the seen surface, conservative where nothing was seen;
- ``pipeline``: cloud → segmentation → object frame → reconstruction, timed.
"""
