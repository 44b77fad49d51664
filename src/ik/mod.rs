//! Inverse kinematics: every solution of a pose (being written).
