//! Rigid-body dynamics: RNEA with friction and its derivatives (being written).
