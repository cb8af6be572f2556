"""The ball-on-plate rig: the plant, the arm firmware, plate motion, camera, ball estimator, reference."""
