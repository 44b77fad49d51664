//! Robot loading, validation and kinematics (issue: foundation).
