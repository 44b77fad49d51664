//! The time-optimal multiple-shooting OCP (being written).
