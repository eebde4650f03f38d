"""A flexitraj robot written out: URDF (:mod:`~flexitraj.export.urdf`) and MJCF for
MuJoCo (:mod:`~flexitraj.export.mjcf`)."""
